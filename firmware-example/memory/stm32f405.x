/* STM32F405RG (ODrive v3): 1 MiB flash, 128 KiB SRAM1+SRAM2 (the 64 KiB CCM at 0x1000_0000 is unused).
   The program gets sectors 0-9 (768 KiB); sectors 10-11 (0x080C_0000-0x080F_FFFF) hold the
   settings and phi-hat (firmware_example::storage::layout). */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 768K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
