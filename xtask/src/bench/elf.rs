//! What the linked firmware contains: section sizes (llvm-size), and the static call graph
//! from the disassembly (llvm-objdump), which gives the code size reachable from a function
//! and whether any f64 soft-float routine is reachable from it.

use std::collections::{BTreeMap, BTreeSet};

/// `_ZN4core3fmt5write17h0123456789abcdefE` → `core::fmt::write` (legacy and v0 Rust
/// mangling, hash left out); other names unchanged.
pub fn demangle(name: &str) -> String {
    format!("{:#}", rustc_demangle::demangle(name))
}

/// A panic entry point: `core::panicking::*` or the panic handler (`rust_begin_unwind`).
pub fn is_panic(name: &str) -> bool {
    let d = demangle(name);
    d.contains("core::panicking") || d.contains("rust_begin_unwind")
}

/// One function of the disassembly.
#[derive(Clone, Debug, Default)]
pub struct Function {
    /// Bytes, from the symbol table.
    pub size: u64,
    /// Functions it branches to (calls and tail calls).
    pub callees: BTreeSet<String>,
    /// It calls through a register (`blx rN`), which the static graph cannot follow.
    pub indirect: bool,
    /// Start address (Thumb bit cleared), from the symbol table.
    pub address: u32,
}

/// The call graph of a binary.
#[derive(Clone, Debug, Default)]
pub struct CallGraph {
    pub functions: BTreeMap<String, Function>,
}

/// One instruction of the disassembly.
#[derive(Clone, Debug, PartialEq)]
pub struct Insn {
    /// Bytes (2 or 4), from the raw encoding or the next address.
    pub size: u32,
    pub mnemonic: String,
    pub operands: String,
    /// Index into [`Disassembly::files`] of the source file of the innermost inlined code
    /// (DWARF line table, `llvm-objdump -l`), if any.
    pub file: Option<usize>,
    /// Index into [`Disassembly::functions`] of the symbol it belongs to.
    pub function: usize,
}

/// `llvm-objdump -d -l` output, by address.
#[derive(Clone, Debug, Default)]
pub struct Disassembly {
    pub insns: BTreeMap<u32, Insn>,
    pub files: Vec<String>,
    /// Symbol names (mangled) with their start address.
    pub functions: Vec<(String, u32)>,
}

/// Parses `llvm-objdump -d [-l]` output, with or without raw instruction bytes.
pub fn disassembly(objdump: &str) -> Disassembly {
    let mut d = Disassembly::default();
    let mut file_index: BTreeMap<String, usize> = BTreeMap::new();
    let mut file = None;
    let mut last: Option<u32> = None;
    for line in objdump.lines() {
        if let Some((addr, name)) = header(line) {
            d.functions.push((name, addr));
            file = None;
            last = None;
            continue;
        }
        if let Some(comment) = line.strip_prefix("; ") {
            if let Some(path) = source_file(comment) {
                let n = file_index.len();
                let i = *file_index.entry(path.to_string()).or_insert(n);
                if i == d.files.len() {
                    d.files.push(path.to_string());
                }
                file = Some(i);
            }
            continue;
        }
        let Some((addr, raw, mnemonic, operands)) = instruction(line) else {
            continue;
        };
        if d.functions.is_empty() {
            continue;
        }
        // Raw bytes are printed as 16-bit halfwords ("b510", "f7fd fc5d").
        let raw_bytes = raw.split_whitespace().map(|h| h.len() as u32 / 2).sum::<u32>();
        if let Some(prev) = last.and_then(|a| d.insns.get_mut(&a)) {
            if prev.size == 0 {
                prev.size = addr.saturating_sub(last.unwrap_or(addr));
            }
        }
        d.insns.insert(
            addr,
            Insn {
                size: raw_bytes,
                mnemonic: mnemonic.to_string(),
                operands: operands.to_string(),
                file,
                function: d.functions.len() - 1,
            },
        );
        last = Some(addr);
    }
    if let Some(prev) = last.and_then(|a| d.insns.get_mut(&a)) {
        if prev.size == 0 {
            prev.size = 2;
        }
    }
    d
}

/// `/work/x/src/a.rs:12` → `/work/x/src/a.rs` (a line-table comment, not an inline marker).
fn source_file(comment: &str) -> Option<&str> {
    if comment.contains(" inlined into ") || comment.ends_with("():") {
        return None;
    }
    let (path, line) = comment.rsplit_once(':')?;
    (line.chars().all(|c| c.is_ascii_digit()) && !line.is_empty()).then_some(path)
}

/// Parses `llvm-objdump -d` output (mangled names, with or without `-l` and raw bytes) and
/// `llvm-nm -S` output for the sizes.
#[cfg(test)]
pub fn call_graph(objdump: &str, nm: &str) -> CallGraph {
    graph_of(&disassembly(objdump), nm)
}

/// The call graph of a parsed disassembly.
pub fn graph_of(d: &Disassembly, nm: &str) -> CallGraph {
    let mut g = CallGraph::default();
    for (name, _) in &d.functions {
        g.functions.entry(name.clone()).or_default();
    }
    for insn in d.insns.values() {
        let Some((cur, _)) = d.functions.get(insn.function) else {
            continue;
        };
        let mnemonic = insn.mnemonic.as_str();
        let is_branch = mnemonic.starts_with('b') || mnemonic.starts_with("cb");
        if !is_branch
            || mnemonic.starts_with("bic")
            || mnemonic.starts_with("bfc")
            || mnemonic.starts_with("bfi")
        {
            continue;
        }
        if let Some(target) = branch_target(&insn.operands) {
            if target != *cur {
                if let Some(f) = g.functions.get_mut(cur) {
                    f.callees.insert(target);
                }
            }
        } else if (mnemonic == "blx" || mnemonic == "bx") && insn.operands.trim() != "lr" {
            if let Some(f) = g.functions.get_mut(cur) {
                f.indirect = true;
            }
        }
    }
    for line in nm.lines() {
        let parts: Vec<&str> = line.split_whitespace().collect();
        if let [addr, size, kind, name] = parts[..] {
            if kind.eq_ignore_ascii_case("t") {
                if let (Some(f), Ok(s), Ok(a)) = (
                    g.functions.get_mut(name),
                    u64::from_str_radix(size, 16),
                    u32::from_str_radix(addr, 16),
                ) {
                    f.size = s;
                    f.address = a & !1;
                }
            }
        }
    }
    g
}

fn header(line: &str) -> Option<(u32, String)> {
    let (addr, rest) = line.split_once(' ')?;
    if addr.is_empty() || !addr.chars().all(|c| c.is_ascii_hexdigit()) {
        return None;
    }
    let name = rest.strip_prefix('<')?.strip_suffix(">:")?;
    Some((u32::from_str_radix(addr, 16).ok()?, name.to_string()))
}

/// `   18e40: b5f0         \tpush\t{r4, lr}` → (address, raw bytes, mnemonic, operands).
fn instruction(line: &str) -> Option<(u32, &str, &str, &str)> {
    let (addr, rest) = line.trim_start().split_once(':')?;
    if addr.is_empty() || !addr.chars().all(|c| c.is_ascii_hexdigit()) {
        return None;
    }
    let mut parts = rest.splitn(3, '\t');
    let raw = parts.next()?;
    let mnemonic = parts.next()?.trim();
    if mnemonic.is_empty() {
        return None;
    }
    let operands = parts.next().unwrap_or("").trim();
    Some((
        u32::from_str_radix(addr, 16).ok()?,
        raw.trim(),
        mnemonic,
        operands,
    ))
}

fn branch_target(operands: &str) -> Option<String> {
    let start = operands.find('<')?;
    let end = operands.rfind('>')?;
    let inner = operands.get(start + 1..end)?;
    let name = inner.split('+').next()?;
    Some(name.to_string())
}

impl CallGraph {
    /// Every function reachable from `root` (itself included), and whether any of them
    /// calls through a register.
    pub fn reachable(&self, root: &str) -> (BTreeSet<String>, bool) {
        let mut seen = BTreeSet::new();
        let mut indirect = false;
        let mut todo = vec![root.to_string()];
        while let Some(n) = todo.pop() {
            if !seen.insert(n.clone()) {
                continue;
            }
            if let Some(f) = self.functions.get(&n) {
                indirect |= f.indirect;
                todo.extend(f.callees.iter().cloned());
            }
        }
        (seen, indirect)
    }

    /// Bytes of code in `set`.
    pub fn size_of(&self, set: &BTreeSet<String>) -> u64 {
        set.iter()
            .filter_map(|n| self.functions.get(n))
            .map(|f| f.size)
            .sum()
    }
}

/// A double-precision soft-float routine of the ARM EABI run-time or compiler-rt
/// (`__aeabi_dadd`, `__aeabi_f2d`, `__muldf3`, `__extendsfdf2`, …).
pub fn is_f64_soft_float(name: &str) -> bool {
    const AEABI: [&str; 7] = [
        "__aeabi_d",
        "__aeabi_f2d",
        "__aeabi_i2d",
        "__aeabi_ui2d",
        "__aeabi_l2d",
        "__aeabi_ul2d",
        "__aeabi_cd",
    ];
    if AEABI.iter().any(|p| name.starts_with(p)) {
        return true;
    }
    let Some(base) = name.strip_prefix("__") else {
        return false;
    };
    [
        "df2", "df3", "dfsf", "sfdf", "sidf", "didf", "tidf", "dfsi", "dfdi", "dfti", "unsdf", "unddf",
    ]
    .iter()
    .any(|p| base.contains(p))
}

/// `llvm-size -A` output → section → bytes.
pub fn sections(size_a: &str) -> BTreeMap<String, u64> {
    let mut out = BTreeMap::new();
    for line in size_a.lines() {
        let parts: Vec<&str> = line.split_whitespace().collect();
        if let [name, size, _addr] = parts[..] {
            if name.starts_with('.') {
                if let Ok(s) = size.parse::<u64>() {
                    out.insert(name.to_string(), s);
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const DUMP: &str = "
target/app:	file format elf32-littlearm

Disassembly of section .text:

00000400 <bench_step>:
     400:      	push	{r4, lr}
     402:      	bl	0x500 <_ZN4core3foo17h0E>
     406:      	beq	0x40a <bench_step+0xa>
     40a:      	pop	{r4, pc}

00000500 <_ZN4core3foo17h0E>:
     500:      	b.w	0x600 <__aeabi_dmul>

00000600 <__aeabi_dmul>:
     600:      	bx	lr

00000700 <main>:
     700:      	blx	r3
     702:      	bl	0x400 <bench_step>
";
    const NM: &str = "00000401 0000000c T bench_step
00000501 00000004 t _ZN4core3foo17h0E
00000601 00000002 T __aeabi_dmul
00000701 00000008 T main
";

    #[test]
    fn follows_calls_and_tail_calls() {
        let g = call_graph(DUMP, NM);
        let (set, indirect) = g.reachable("bench_step");
        assert!(set.contains("__aeabi_dmul"));
        assert!(!indirect);
        assert_eq!(g.size_of(&set), 12 + 4 + 2);
        assert!(set.iter().any(|n| is_f64_soft_float(n)));
        let (_, indirect) = g.reachable("main");
        assert!(indirect);
        let (set, _) = g.reachable("__aeabi_dmul");
        assert_eq!(set.len(), 1);
    }

    #[test]
    fn reads_raw_bytes_and_source_lines() {
        let dump = "00000d80 <tramp>:\n; tramp():\n; /w/src/a.rs:10\n     d80: b510         \tpush\t{r4, lr}\n\
                    ; /w/src/b.rs:3:1: x inlined into tramp\n; /w/src/b.rs:4\n     d82: f7fd fc5d    \tbl\t0x600 <f>\n\
                    \n00000d86 <g>:\n     d86: 4770         \tbx\tlr\n";
        let d = disassembly(dump);
        let a = &d.insns[&0xd80];
        assert_eq!(
            (a.size, a.mnemonic.as_str(), a.operands.as_str()),
            (2, "push", "{r4, lr}")
        );
        assert_eq!(d.files[a.file.unwrap()], "/w/src/a.rs");
        let b = &d.insns[&0xd82];
        assert_eq!((b.size, d.files[b.file.unwrap()].as_str()), (4, "/w/src/b.rs"));
        assert_eq!(d.insns[&0xd86].function, 1);
        let g = graph_of(&d, "");
        assert!(g.functions["tramp"].callees.contains("f"));
    }

    #[test]
    fn demangles_legacy_and_v0_names() {
        assert_eq!(
            demangle("_ZN4core3fmt5write17h0123456789abcdefE"),
            "core::fmt::write"
        );
        assert_eq!(demangle("__aeabi_memcpy"), "__aeabi_memcpy");
        assert_eq!(
            demangle("_RNvNtCs7NhdfSRABLd_17compiler_builtins3mem6memcpy"),
            "compiler_builtins::mem::memcpy"
        );
        assert!(is_panic("_RNvNtCs7ldSeZOOJos_4core9panicking9panic_fmt"));
        assert!(is_panic(
            "_ZN4core9panicking18panic_bounds_check17h0123456789abcdefE"
        ));
        assert!(is_panic("_RNvCsfLfy6EI15iL_7___rustc17rust_begin_unwind"));
        assert!(!is_panic(
            "_ZN15controller_core6scalar11sin_cos_f3217h0123456789abcdefE"
        ));
    }

    #[test]
    fn recognises_soft_float_names() {
        for n in [
            "__aeabi_dadd",
            "__aeabi_f2d",
            "__aeabi_d2f",
            "__muldf3",
            "__extendsfdf2",
            "__aeabi_dcmplt",
        ] {
            assert!(is_f64_soft_float(n), "{n}");
        }
        for n in [
            "__aeabi_fadd",
            "__aeabi_memcpy",
            "__mulsf3",
            "bench_step",
            "memcpy",
        ] {
            assert!(!is_f64_soft_float(n), "{n}");
        }
    }

    #[test]
    fn reads_llvm_size() {
        let s = sections("app  :\nsection   size   addr\n.vector_table  1024  0\n.text  5000  1024\n.bss 12 536870912\nTotal 6036\n");
        assert_eq!(s.get(".text"), Some(&5000));
        assert_eq!(s.get(".bss"), Some(&12));
        assert_eq!(s.len(), 3);
    }
}
