//! The supervision cases of the bench: one `Supervisor::tick` (observer +
//! supervisor) on a quiet tick, on the tick a detection fires, and on the tick a load is
//! taken into the model; the observer alone; one tick of each reaction. Each is prepared
//! here (portable, so the host tests check that a prepared case is the case it says) and
//! measured by the firmware.
//!
//! The arm is held at a benchmark state's θ, moving at its θ̇ (so p = Mθ̇ and Cᵀθ̇ do real
//! work), with τ = G + F_dθ̇ − Cᵀθ̇: the torque for which the model predicts no change of
//! momentum, so the residual settles at zero. θ̇ carries a dither of up to 10⁻⁴ rad/s (steps of 10⁻⁷) that never
//! repeats within the run, as a live sensor's noise does (or the frozen-reading check fires).
//! The trigonometry is the step's, passed in (`TickInput::trig`), as on the firmware.

use controller_core::model::dynamics::{coriolis_transpose_times_velocity, friction, gravity};
use controller_core::model::kinematics::Kinematics;
use controller_core::model::trig::JointTrig;
use controller_core::supervision::{
    Command, Event, EventKind, MomentumObserver, ReactionConfig, ReactionInput, Reactions, SensorFault,
    Supervisor, SupervisorConfig, TickInput, TickOutput,
};
use controller_core::{ArmGeometry, DynamicParameters, Joint, ParameterVector, Real};
use nalgebra::{Vector2, Vector3};

use crate::BenchState;

/// Servo period of the supervision cases, s (the paper's 10 kHz).
pub const SAMPLE_PERIOD: f64 = 1e-4;

/// Ticks before a quiet tick is measured (past the bench configuration's arming time).
pub const WARM_UP_TICKS: u32 = 64;

/// Which `Supervisor::tick` is measured.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SupervisorCase {
    /// Armed, no event: what the servo loop pays on almost every tick.
    Quiet,
    /// The tick a push on joint 3 is detected: the debounce is full and the change is
    /// classified (the fit of a tip force, the isolation test).
    Event,
    /// The tick a detected 1 kg load is fitted and taken into the observer's model (the end
    /// of its settle time; shortened here, so the fit sees only part of the load).
    LoadTakenIn,
    /// Armed, no event, with a load in the observer's model (φ + m·φ_tip on every tick).
    QuietLoaded,
    /// Within the arming time (residual events not armed yet; the same holds during a load's
    /// settle time): the countdown runs.
    Arming,
}

/// Which reaction's tick is measured.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReactionCase {
    /// The collision reflex, retracting (gravity, damping, back-off along the change).
    Reflex,
    /// Stop1 after a joint limit, decelerating (ramp reference, gravity + PD).
    Stop1,
    /// Stop1 after a frozen θ₂ reading, decelerating without that sensor (its held angle's
    /// trigonometry recomputed).
    SensorStop,
}

/// The supervisor configuration the bench measures: the paper's at 10 kHz, with the arming
/// and load-settle times shortened to 5 ms so that the measured tick is reached in a few
/// dozen ticks (neither changes what one tick does).
pub fn supervisor_config<T: Real>() -> SupervisorConfig<T> {
    let mut c = SupervisorConfig::paper(T::lit(SAMPLE_PERIOD));
    c.residual.arming_time = T::lit(0.005);
    c.residual.load_settle_time = T::lit(0.005);
    c
}

/// θ̇ at tick `k`: the state's, plus a dither that does not repeat within 1000 ticks.
fn dithered<T: Real>(velocity: &Vector3<T>, k: u32) -> Vector3<T> {
    let d = T::lit(1e-7 * f64::from(k.wrapping_mul(7919) % 1000) + 1e-7);
    velocity.add_scalar(d)
}

/// The held arm at one benchmark state: what one tick reads.
#[derive(Clone, Copy, Debug)]
pub struct HeldArm<T: Real> {
    /// The step's trigonometry at θ.
    pub trig: JointTrig<T>,
    /// θ, rad.
    pub position: Vector3<T>,
    /// θ̇ of the next tick, rad/s.
    pub velocity: Vector3<T>,
    /// τ of the next tick, N·m.
    pub torque: Vector3<T>,
    /// The model handed to the supervisor (the paper's φ).
    pub parameters: ParameterVector<T>,
    /// θ̇ without the dither.
    base_velocity: Vector3<T>,
    /// τ = G + F_dθ̇ − Cᵀθ̇.
    base_torque: Vector3<T>,
    /// Ticks read so far.
    k: u32,
}

impl<T: Real> HeldArm<T> {
    /// The arm at `state`, before its first tick.
    pub fn new(state: &BenchState) -> Self {
        let phi = DynamicParameters::<T>::paper();
        let position = state.theta::<T>();
        let velocity = state.theta_dot::<T>();
        let trig = JointTrig::new(&position);
        let base_torque = gravity(&ArmGeometry::paper(), &phi, &trig) + friction(&phi, &velocity)
            - coriolis_transpose_times_velocity(&phi, &trig, &velocity);
        Self {
            trig,
            position,
            velocity: dithered(&velocity, 0),
            torque: base_torque,
            parameters: phi.to_vector(),
            base_velocity: velocity,
            base_torque,
            k: 0,
        }
    }

    /// This tick's input.
    #[inline(always)]
    pub fn input(&self) -> TickInput<'_, T> {
        TickInput {
            trig: &self.trig,
            position: &self.position,
            velocity: &self.velocity,
            applied_torque: &self.torque,
            parameters: &self.parameters,
        }
    }

    /// Moves on to the next tick's reading, with `extra` added to τ (a torque that does not
    /// move the held arm: to the observer an external torque of −`extra`).
    fn advance(&mut self, extra: Vector3<T>) {
        self.k += 1;
        self.velocity = dithered(&self.base_velocity, self.k);
        self.torque = self.base_torque + extra;
    }

    /// The τ that holds a point mass `mass` (kg) at the tip: to the observer, the tip force
    /// (0, −m·g) of the load, Jᵀ(0, −m·g).
    fn tip_load_torque(&self, mass: T) -> Vector3<T> {
        let g = ArmGeometry::<T>::paper();
        let j = Kinematics::new(&g, &self.trig, &Vector3::zeros()).jacobian;
        j.transpose() * Vector2::new(T::zero(), mass * g.gravity)
    }
}

/// A supervisor ready for its measured tick, and what that tick returned.
#[derive(Clone, Copy, Debug)]
pub struct SupervisorBench<T: Real> {
    /// The supervisor before the measured tick.
    pub supervisor: Supervisor<T>,
    /// The measured tick's reading.
    pub arm: HeldArm<T>,
    /// What the measured tick returned (written in place, as a caller that keeps it would).
    pub output: TickOutput<T>,
}

impl<T: Real> SupervisorBench<T> {
    /// The measured call: one `Supervisor::tick`.
    #[inline(always)]
    pub fn tick(&mut self) {
        self.output = self.supervisor.tick(&self.arm.input());
    }

    /// A supervisor at `state` whose next tick is `case`, on a tick ≡ `slot` (mod 4) — the
    /// supervisor visits one joint's limits and frozen check per tick in four slots, so the
    /// four benchmark states cover the four slots.
    /// The case is checked on a copy: its tick does what the case says.
    pub fn prepared(state: &BenchState, slot: u32, case: SupervisorCase) -> Result<Self, &'static str> {
        let b = Self::unchecked(state, slot, case)?;
        let mut probe = b;
        probe.tick();
        let out = probe.output;
        let fine = match case {
            SupervisorCase::Quiet | SupervisorCase::QuietLoaded => out.armed && out.event.is_none(),
            SupervisorCase::Arming => !out.armed && out.event.is_none(),
            SupervisorCase::Event => out.event.is_some(),
            SupervisorCase::LoadTakenIn => probe.supervisor.load() > b.supervisor.load(),
        };
        if !fine {
            return Err("the prepared supervisor tick is not the case it should be");
        }
        if b.next_tick() % 4 != slot % 4 {
            return Err("the prepared supervisor tick is on the wrong slot");
        }
        Ok(b)
    }

    fn unchecked(state: &BenchState, slot: u32, case: SupervisorCase) -> Result<Self, &'static str> {
        match case {
            SupervisorCase::Quiet => Self::quiet(state, WARM_UP_TICKS + slot % 4),
            SupervisorCase::Arming => Self::quiet(state, WARM_UP_TICKS / 4 + slot % 4),
            // The detection's tick depends on when the push starts: start it later until the
            // event falls on the slot wanted.
            SupervisorCase::Event | SupervisorCase::LoadTakenIn => (0..4)
                .find_map(|delay| {
                    Self::pushed(state, case, delay)
                        .ok()
                        .filter(|b| b.next_tick() % 4 == slot % 4)
                })
                .ok_or("no push delay puts the event on the slot wanted"),
            SupervisorCase::QuietLoaded => {
                let mut s = Self::pushed(state, SupervisorCase::LoadTakenIn, 0)?;
                let push = s.arm.torque - s.arm.base_torque;
                let after = 8 + (slot + 4 - s.next_tick() % 4) % 4;
                for _ in 0..after {
                    if s.supervisor.tick(&s.arm.input()).event.is_some() {
                        return Err("an event after the load was taken in");
                    }
                    s.arm.advance(push);
                }
                Ok(s)
            }
        }
    }

    /// The tick index of the measured tick.
    pub fn next_tick(&self) -> u32 {
        self.arm.k
    }

    /// After `ticks` quiet ticks.
    fn quiet(state: &BenchState, ticks: u32) -> Result<Self, &'static str> {
        let mut s = Self::fresh(state)?;
        for _ in 0..ticks {
            if s.supervisor.tick(&s.arm.input()).event.is_some() {
                return Err("an event while warming up the supervisor");
            }
            s.arm.advance(Vector3::zeros());
        }
        Ok(s)
    }

    fn fresh(state: &BenchState) -> Result<Self, &'static str> {
        Ok(Self {
            supervisor: Supervisor::new(&supervisor_config())
                .map_err(|_| "supervisor configuration refused")?,
            arm: HeldArm::new(state),
            output: TickOutput {
                change: [T::zero(); 3],
                armed: false,
                event: None,
            },
        })
    }

    /// Warm-up, then from `WARM_UP_TICKS + delay` a push: 1 N·m on joint 3 (`Event`) or a
    /// 1 kg tip load (`LoadTakenIn`), up to the tick before the measured one.
    fn pushed(state: &BenchState, case: SupervisorCase, delay: u32) -> Result<Self, &'static str> {
        let mut s = Self::fresh(state)?;
        let push = match case {
            SupervisorCase::LoadTakenIn => s.arm.tip_load_torque(T::one()),
            _ => Vector3::new(T::zero(), T::zero(), T::one()),
        };
        let start = WARM_UP_TICKS + delay;
        let mut load_change_seen = false;
        for k in 0..start + 2000 {
            let extra = if k >= start { push } else { Vector3::zeros() };
            s.arm.torque = s.arm.base_torque + extra;
            // Would the next tick be the one wanted? Ask a copy.
            let mut probe = s.supervisor;
            let out = probe.tick(&s.arm.input());
            if out.event.is_some() && k < start {
                return Err("an event while warming up the supervisor");
            }
            let wanted = match case {
                SupervisorCase::LoadTakenIn => load_change_seen && probe.load() != s.supervisor.load(),
                _ => out.event.is_some(),
            };
            if wanted {
                return Ok(s);
            }
            if let Some(e) = out.event {
                if e.kind != EventKind::LoadChange || load_change_seen {
                    return Err("an unexpected event while preparing the supervisor");
                }
                load_change_seen = true;
            }
            s.supervisor = probe;
            s.arm.advance(extra);
        }
        Err("the push was not detected within 2000 ticks")
    }
}

/// The momentum observer alone, ready for its measured update.
#[derive(Clone, Copy, Debug)]
pub struct ObserverBench<T: Real> {
    /// The observer before the measured update.
    pub observer: MomentumObserver<T>,
    /// The measured update's reading.
    pub arm: HeldArm<T>,
    /// r_o of the measured update.
    pub residual: Vector3<T>,
}

impl<T: Real> ObserverBench<T> {
    /// The measured call: one `MomentumObserver::update`.
    #[inline(always)]
    pub fn update(&mut self) {
        let a = &self.arm;
        self.residual = self
            .observer
            .update(&a.trig, &a.velocity, &a.torque, &a.parameters);
    }

    /// An observer at `state` after [`WARM_UP_TICKS`] updates.
    pub fn prepared(state: &BenchState) -> Result<Self, &'static str> {
        let c = supervisor_config::<T>();
        let mut b = Self {
            observer: MomentumObserver::new(&c.observer, c.geometry)
                .map_err(|_| "observer configuration refused")?,
            arm: HeldArm::new(state),
            residual: Vector3::zeros(),
        };
        for _ in 0..WARM_UP_TICKS {
            b.update();
            b.arm.advance(Vector3::zeros());
        }
        Ok(b)
    }
}

/// Ticks a reaction runs before the measured one.
pub const REACTION_WARM_UP_TICKS: u32 = 10;

/// A reaction running at one benchmark state, ready for its measured tick.
#[derive(Clone, Copy, Debug)]
pub struct ReactionBench<T: Real> {
    /// The reactions, one running.
    pub reactions: Reactions<T>,
    /// θ and its trigonometry, θ̇ and φ as the supervisor's tick reads them.
    pub arm: HeldArm<T>,
    /// The supervisor's change d (what the reflex backs off along), N·m.
    pub change: [T; 3],
    /// What the measured tick commanded.
    pub command: Option<Command<T>>,
}

impl<T: Real> ReactionBench<T> {
    /// The measured call: one `Reactions::tick`.
    #[inline(always)]
    pub fn tick(&mut self) {
        let a = &self.arm;
        self.command = self.reactions.tick(&ReactionInput {
            trig: &a.trig,
            position: &a.position,
            velocity: &a.velocity,
            parameters: &a.parameters,
            change: &self.change,
        });
    }

    /// `case` started by its event at `state` and run for [`REACTION_WARM_UP_TICKS`].
    pub fn prepared(state: &BenchState, case: ReactionCase) -> Result<Self, &'static str> {
        let (kind, joint) = match case {
            ReactionCase::Reflex => (EventKind::Collision, Joint::Third),
            ReactionCase::Stop1 => (EventKind::JointLimit, Joint::Third),
            ReactionCase::SensorStop => (
                EventKind::SensorInconsistent(SensorFault::FrozenReading),
                Joint::Second,
            ),
        };
        let mut b = Self {
            reactions: Reactions::new(&ReactionConfig::paper(T::lit(SAMPLE_PERIOD)))
                .map_err(|_| "reaction configuration refused")?,
            arm: HeldArm::new(state),
            change: [T::lit(0.1), T::lit(-0.2), T::lit(0.6)],
            command: None,
        };
        let event = Event { kind, joint, tick: 0 };
        let a = &b.arm;
        b.reactions.on_event(
            &event,
            &ReactionInput {
                trig: &a.trig,
                position: &a.position,
                velocity: &a.velocity,
                parameters: &a.parameters,
                change: &b.change,
            },
        );
        for _ in 0..REACTION_WARM_UP_TICKS {
            b.tick();
            if !b.command.is_some_and(|c| c.drive_enabled && !c.brake) {
                return Err("the reaction is not decelerating or retracting");
            }
            b.arm.advance(Vector3::zeros());
        }
        Ok(b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::STATES;
    use controller_core::supervision::reaction::{controlled_stop::StopPhase, reflex::ReflexPhase, Active};

    /// Each prepared supervisor case is what it says, in f32 (as measured) and f64.
    fn supervisor_cases<T: Real>() {
        for (i, state) in STATES.iter().enumerate() {
            let slot = i as u32;
            let mut quiet = SupervisorBench::<T>::prepared(state, slot, SupervisorCase::Quiet).unwrap();
            assert_eq!(quiet.next_tick() % 4, slot);
            quiet.tick();
            let out = quiet.output;
            assert!(out.armed && out.event.is_none(), "state {i}: {out:?}");

            let mut arming = SupervisorBench::<T>::prepared(state, slot, SupervisorCase::Arming).unwrap();
            arming.tick();
            assert!(!arming.output.armed && arming.output.event.is_none(), "state {i}");

            let mut event = SupervisorBench::<T>::prepared(state, slot, SupervisorCase::Event).unwrap();
            event.tick();
            let e = event.output.event.expect("the event tick fires");
            assert_eq!((e.joint, e.tick % 4), (Joint::Third, slot), "state {i}: {e}");
            assert!(
                matches!(
                    e.kind,
                    EventKind::Collision | EventKind::SensorInconsistent(SensorFault::TorqueMismatch)
                ),
                "state {i}: {e}"
            );

            let mut load = SupervisorBench::<T>::prepared(state, slot, SupervisorCase::LoadTakenIn).unwrap();
            assert_eq!(load.supervisor.load(), T::zero());
            assert_eq!(load.next_tick() % 4, slot);
            load.tick();
            let kg = load.supervisor.load().to_f64();
            assert!(kg > 0.1, "state {i}: load taken in {kg} kg");

            let mut loaded =
                SupervisorBench::<T>::prepared(state, slot, SupervisorCase::QuietLoaded).unwrap();
            assert_eq!(loaded.next_tick() % 4, slot);
            assert!(loaded.supervisor.load() > T::zero());
            loaded.tick();
            let out = loaded.output;
            assert!(out.armed && out.event.is_none(), "state {i}: {out:?}");
        }
    }

    #[test]
    fn the_supervisor_cases_are_a_quiet_tick_a_detection_and_a_load_taken_in() {
        supervisor_cases::<f32>();
        supervisor_cases::<f64>();
    }

    #[test]
    fn the_observer_case_has_settled_near_zero() {
        for state in &STATES {
            let mut b = ObserverBench::<f32>::prepared(state).unwrap();
            b.update();
            assert!(b.residual.abs().max() < 0.05, "{:?}", b.residual);
        }
    }

    #[test]
    fn each_reaction_case_is_running_the_phase_it_names() {
        for state in &STATES {
            for case in [
                ReactionCase::Reflex,
                ReactionCase::Stop1,
                ReactionCase::SensorStop,
            ] {
                let mut b = ReactionBench::<f32>::prepared(state, case).unwrap();
                b.tick();
                let c = b.command.unwrap();
                assert!(c.drive_enabled && !c.brake, "{case:?}: {c:?}");
                match (case, b.reactions.active()) {
                    (ReactionCase::Reflex, Active::Reflex(r)) => {
                        assert_eq!(r.phase(), ReflexPhase::Retracting)
                    }
                    (ReactionCase::Stop1, Active::Stop(s)) => {
                        assert_eq!((s.phase(), s.distrusted()), (StopPhase::Decelerating, None))
                    }
                    (ReactionCase::SensorStop, Active::Stop(s)) => assert_eq!(
                        (s.phase(), s.distrusted()),
                        (StopPhase::Decelerating, Some(Joint::Second))
                    ),
                    (case, active) => panic!("{case:?}: {active:?}"),
                }
            }
        }
    }
}
