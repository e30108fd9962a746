//! What the linked firmware contains: section sizes (llvm-size), and the static call graph
//! from the disassembly (llvm-objdump), which gives the code size reachable from a function
//! and whether any f64 soft-float routine is reachable from it.

use std::collections::{BTreeMap, BTreeSet};

/// One function of the disassembly.
#[derive(Clone, Debug, Default)]
pub struct Function {
    /// Bytes, from the symbol table.
    pub size: u64,
    /// Functions it branches to (calls and tail calls).
    pub callees: BTreeSet<String>,
    /// It calls through a register (`blx rN`), which the static graph cannot follow.
    pub indirect: bool,
}

/// The call graph of a binary.
#[derive(Clone, Debug, Default)]
pub struct CallGraph {
    pub functions: BTreeMap<String, Function>,
}

/// Parses `llvm-objdump -d --no-show-raw-insn` output (mangled names) and `llvm-nm -S`
/// output for the sizes.
pub fn call_graph(objdump: &str, nm: &str) -> CallGraph {
    let mut g = CallGraph::default();
    let mut current: Option<String> = None;
    for line in objdump.lines() {
        if let Some(name) = header(line) {
            g.functions.entry(name.clone()).or_default();
            current = Some(name);
            continue;
        }
        let Some(cur) = current.as_ref() else { continue };
        let Some((mnemonic, operands)) = instruction(line) else {
            continue;
        };
        let is_branch = mnemonic.starts_with('b') || mnemonic.starts_with("cb");
        if !is_branch
            || mnemonic.starts_with("bic")
            || mnemonic.starts_with("bfc")
            || mnemonic.starts_with("bfi")
        {
            continue;
        }
        if let Some(target) = branch_target(operands) {
            if target != *cur {
                if let Some(f) = g.functions.get_mut(cur) {
                    f.callees.insert(target);
                }
            }
        } else if (mnemonic == "blx" || mnemonic == "bx") && operands.trim() != "lr" {
            if let Some(f) = g.functions.get_mut(cur) {
                f.indirect = true;
            }
        }
    }
    for line in nm.lines() {
        let parts: Vec<&str> = line.split_whitespace().collect();
        if let [_, size, kind, name] = parts[..] {
            if kind.eq_ignore_ascii_case("t") {
                if let (Some(f), Ok(s)) = (g.functions.get_mut(name), u64::from_str_radix(size, 16)) {
                    f.size = s;
                }
            }
        }
    }
    g
}

fn header(line: &str) -> Option<String> {
    let (addr, rest) = line.split_once(' ')?;
    if addr.is_empty() || !addr.chars().all(|c| c.is_ascii_hexdigit()) {
        return None;
    }
    let name = rest.strip_prefix('<')?.strip_suffix(">:")?;
    Some(name.to_string())
}

fn instruction(line: &str) -> Option<(&str, &str)> {
    let (addr, rest) = line.trim_start().split_once(':')?;
    if addr.is_empty() || !addr.chars().all(|c| c.is_ascii_hexdigit()) {
        return None;
    }
    let rest = rest.trim_start();
    let (mnemonic, operands) = rest.split_once(char::is_whitespace).unwrap_or((rest, ""));
    Some((mnemonic, operands))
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
