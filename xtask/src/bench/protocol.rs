//! The bench firmware's output protocol: parsing, the tick → instruction conversion and
//! the harness validation. Pure functions, unit-tested on the host.

use std::collections::BTreeMap;

/// Virtual ns per instruction at `-icount shift=10` over ns per counter tick (25 MHz):
/// instructions = ticks · 40 / 1024.
const NS_PER_TICK: u64 = 40;
const NS_PER_INSTRUCTION: u64 = 1024;

/// One function at one state, converted.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    pub state: usize,
    pub instructions: u64,
    pub stack_bytes: u64,
}

/// f32 and f64 torques of one step at one state.
#[derive(Clone, Debug, PartialEq)]
pub struct Torque {
    pub function: String,
    pub state: usize,
    pub tau32: [f64; 3],
    pub tau64: [f64; 3],
}

/// One known sequence of the harness validation.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    pub name: String,
    pub instructions: u64,
    pub expected_instructions: u64,
    pub stack_bytes: u64,
    pub expected_stack_bytes: u64,
}

/// An entry the firmware could not measure, with its reason.
#[derive(Clone, Debug, PartialEq)]
pub struct Missing {
    pub key: String,
    pub why: String,
}

/// A validated run of the firmware on one machine.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Run {
    /// Instructions of the fixed call overhead that were subtracted.
    pub overhead: u64,
    /// The harness validation, in the firmware's order.
    pub calibration: Vec<Calibration>,
    /// Function → samples in state order (insertion order of functions kept separately).
    pub functions: BTreeMap<String, Vec<Sample>>,
    pub order: Vec<String>,
    pub torques: Vec<Torque>,
    pub ram: BTreeMap<String, u64>,
    /// Entries the firmware could not measure, with its reason.
    pub missing: Vec<Missing>,
    /// Constants of the core the firmware printed (`const <name> <f32 bits>`).
    pub constants: BTreeMap<String, f32>,
}

impl Run {
    /// Maximum instructions and stack over the states.
    pub fn max(&self, function: &str) -> Option<(u64, u64)> {
        let s = self.functions.get(function)?;
        let i = s.iter().map(|x| x.instructions).max()?;
        let b = s.iter().map(|x| x.stack_bytes).max()?;
        Some((i, b))
    }
}

/// The only counter QEMU can use: SysTick, counting down, 24 bits.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Direction {
    Down24,
}

fn ticks(direction: Direction, t0: u64, t1: u64) -> u64 {
    match direction {
        Direction::Down24 => t0.wrapping_sub(t1) & 0x00FF_FFFF,
    }
}

/// round(ticks · 40 / 1024), and an error unless the reading sits on an instruction
/// boundary (it does exactly when QEMU runs with `-icount shift=10`).
pub fn instructions_from_ticks(ticks: u64) -> Result<u64, String> {
    let scaled = ticks * NS_PER_TICK;
    let n = (scaled + NS_PER_INSTRUCTION / 2) / NS_PER_INSTRUCTION;
    let off = (scaled as i64 - (n * NS_PER_INSTRUCTION) as i64).abs();
    // One tick (40 ns) of phase either side is the only slack.
    if off > NS_PER_TICK as i64 {
        return Err(format!(
            "{ticks} ticks is not a whole number of instructions at 1024 ns each (off by {off} ns): \
             is QEMU running with -icount shift=10?"
        ));
    }
    Ok(n)
}

fn num(field: Option<&str>, line: &str) -> Result<u64, String> {
    field
        .and_then(|f| f.parse::<u64>().ok())
        .ok_or_else(|| format!("malformed line `{line}`"))
}

/// Parses and validates the firmware output of one machine.
pub fn parse(output: &str) -> Result<Run, String> {
    let mut run = Run::default();
    let mut direction = None;
    let mut ended = false;
    let mut overhead: Option<u64> = None;
    for line in output.lines() {
        let mut f = line.split_whitespace();
        match f.next() {
            Some("bench") => {
                let version = f.next();
                let counter = f.next();
                if version != Some("1") {
                    return Err(format!("unknown protocol `{line}`"));
                }
                direction = match counter {
                    Some("counter=systick") => Some(Direction::Down24),
                    Some("counter=dwt") => {
                        return Err("this firmware reads DWT CYCCNT (board build): QEMU has no DWT".into())
                    }
                    _ => return Err(format!("unknown counter in `{line}`")),
                };
            }
            Some("cal") => {
                let d = direction.ok_or("`cal` before the header")?;
                let name = f
                    .next()
                    .ok_or_else(|| format!("malformed line `{line}`"))?
                    .to_string();
                let (t0, t1) = (num(f.next(), line)?, num(f.next(), line)?);
                let stack = num(f.next(), line)?;
                let (want_i, want_s) = (num(f.next(), line)?, num(f.next(), line)?);
                let raw = instructions_from_ticks(ticks(d, t0, t1))?;
                let o = match overhead {
                    Some(o) => o,
                    None => {
                        // The first sequence is `bx lr` alone: one instruction of its own.
                        let o = raw
                            .checked_sub(want_i)
                            .ok_or_else(|| format!("calibration `{name}` shorter than itself"))?;
                        overhead = Some(o);
                        o
                    }
                };
                let got = raw.saturating_sub(o);
                if got != want_i || stack != want_s {
                    return Err(format!(
                        "harness validation failed on `{name}`: {got} instructions / {stack} B of stack \
                         measured, {want_i} / {want_s} B known"
                    ));
                }
                run.calibration.push(Calibration {
                    name,
                    instructions: got,
                    expected_instructions: want_i,
                    stack_bytes: stack,
                    expected_stack_bytes: want_s,
                });
            }
            Some("case") => {
                let d = direction.ok_or("`case` before the header")?;
                let o = overhead.ok_or("`case` before the calibration")?;
                let name = f
                    .next()
                    .ok_or_else(|| format!("malformed line `{line}`"))?
                    .to_string();
                let state = num(f.next(), line)? as usize;
                let a = instructions_from_ticks(ticks(d, num(f.next(), line)?, num(f.next(), line)?))?;
                let b = instructions_from_ticks(ticks(d, num(f.next(), line)?, num(f.next(), line)?))?;
                let stack = num(f.next(), line)?;
                if a != b {
                    return Err(format!(
                        "`{name}` at state {state}: two runs gave {a} and {b} instructions"
                    ));
                }
                if stack >= 16 * 1024 {
                    return Err(format!("`{name}` overflowed the painted stack window"));
                }
                if !run.functions.contains_key(&name) {
                    run.order.push(name.clone());
                }
                run.functions.entry(name).or_default().push(Sample {
                    state,
                    instructions: a.saturating_sub(o),
                    stack_bytes: stack,
                });
            }
            Some("tau") => {
                let name = f
                    .next()
                    .ok_or_else(|| format!("malformed line `{line}`"))?
                    .to_string();
                let state = num(f.next(), line)? as usize;
                let mut v = [0.0f64; 6];
                for (k, slot) in v.iter_mut().enumerate() {
                    let h = f.next().ok_or_else(|| format!("malformed line `{line}`"))?;
                    let bits = u64::from_str_radix(h, 16).map_err(|_| format!("malformed line `{line}`"))?;
                    *slot = if k < 3 {
                        f64::from(f32::from_bits(bits as u32))
                    } else {
                        f64::from_bits(bits)
                    };
                }
                run.torques.push(Torque {
                    function: name,
                    state,
                    tau32: [v[0], v[1], v[2]],
                    tau64: [v[3], v[4], v[5]],
                });
            }
            Some("ram") => {
                let name = f
                    .next()
                    .ok_or_else(|| format!("malformed line `{line}`"))?
                    .to_string();
                run.ram.insert(name, num(f.next(), line)?);
            }
            Some("missing") => {
                let name = f
                    .next()
                    .ok_or_else(|| format!("malformed line `{line}`"))?
                    .to_string();
                run.missing.push(Missing {
                    key: name,
                    why: f.collect::<Vec<_>>().join(" "),
                });
            }
            Some("const") => {
                let name = f
                    .next()
                    .ok_or_else(|| format!("malformed line `{line}`"))?
                    .to_string();
                let bits = f
                    .next()
                    .and_then(|h| u32::from_str_radix(h, 16).ok())
                    .ok_or_else(|| format!("malformed line `{line}`"))?;
                run.constants.insert(name, f32::from_bits(bits));
            }
            Some("error") => return Err(format!("the firmware reported: {line}")),
            Some("end") => ended = true,
            _ => {}
        }
    }
    if !ended {
        return Err("the firmware output ended early (no `end` line)".into());
    }
    if run.calibration.len() < 5 {
        return Err("too few calibration sequences".into());
    }
    run.overhead = overhead.unwrap_or(0);
    Ok(run)
}

/// ‖τ32 − τ64‖∞ / ‖τ64‖∞.
pub fn relative_error(t: &Torque) -> f64 {
    let num = t
        .tau32
        .iter()
        .zip(&t.tau64)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let den = t.tau64.iter().map(|b| b.abs()).fold(0.0, f64::max);
    if den > 0.0 {
        num / den
    } else {
        num
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "bench 1 counter=systick
const sin_cos_f32_max_error 33d6bf95
cal empty 16765543 16765466 0 1 0
cal nop10 15790772 15790439 0 11 0
cal nop100 14815335 14812698 0 101 0
cal loop100 12808551 12803329 0 202 0
cal frame64 10335617 10335463 64 4 64
case joint_trig 0 6906138 6901889 6717261 6713012 136
case joint_trig 1 285569 281242 95924 91597 140
tau emk_step 0 40e1b12f 42724eaf c21b1d1d 401c362cc16c1a6e 404e49d56fa3f8b8 c04363a4a2fe6ae4
ram controller 368
end
";

    #[test]
    fn converts_and_validates_a_real_run() {
        let r = parse(GOOD).unwrap();
        assert_eq!(r.overhead, 2);
        // empty: 77 ticks = 3 instructions, 1 of them its own → overhead 2. joint_trig:
        // 4249 ticks = 166 → 164 at state 0; 4327 ticks = 169 → 167 at state 1 (the max).
        assert_eq!(r.max("joint_trig"), Some((167, 140)));
        assert_eq!(r.functions["joint_trig"][0].instructions, 164);
        assert_eq!(r.ram.get("controller"), Some(&368));
        assert_eq!(r.constants.get("sin_cos_f32_max_error"), Some(&1.0e-7));
        let e = relative_error(&r.torques[0]);
        assert!(e < 1e-4 && e > 0.0, "{e}");
    }

    #[test]
    fn a_wrong_calibration_fails() {
        let bad = GOOD.replace(
            "cal nop10 15790772 15790439 0 11 0",
            "cal nop10 15790772 15790439 0 12 0",
        );
        assert!(parse(&bad).unwrap_err().contains("nop10"));
        let bad = GOOD.replace(
            "cal frame64 10335617 10335463 64 4 64",
            "cal frame64 10335617 10335463 60 4 64",
        );
        assert!(parse(&bad).is_err());
    }

    #[test]
    fn readings_off_the_instruction_grid_fail() {
        // 13 ticks = 0.51 instructions: not what -icount shift=10 produces.
        assert!(instructions_from_ticks(13).is_err());
        assert_eq!(instructions_from_ticks(0).unwrap(), 0);
        assert_eq!(instructions_from_ticks(26).unwrap(), 1);
        assert_eq!(instructions_from_ticks(25_677).unwrap(), 1003);
    }

    #[test]
    fn irreproducible_or_truncated_runs_fail() {
        let bad = GOOD.replace("6717261 6713012", "6717261 6712012");
        assert!(parse(&bad).unwrap_err().contains("two runs"));
        assert!(parse(&GOOD.replace("end\n", "")).is_err());
        assert!(parse(&GOOD.replace("counter=systick", "counter=dwt")).is_err());
    }

    #[test]
    fn systick_wraps_modulo_2_pow_24() {
        assert_eq!(ticks(Direction::Down24, 10, 0x00FF_FFF0), 26);
    }
}
