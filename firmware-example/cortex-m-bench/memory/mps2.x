/* QEMU mps2-an386 (Cortex-M4F) and mps2-an500 (Cortex-M7): 4 MiB code memory at 0,
   4 MiB RAM at 0x2000_0000 (the same map on both machines). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
