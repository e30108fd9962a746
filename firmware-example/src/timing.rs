//! Step timing as ODrive's task timers keep it: last and maximum duration, and a deadline.

/// Durations in counts of the board's free-running counter (DWT CYCCNT on a real MCU).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct TaskTimer {
    /// The last step's duration.
    pub last: u32,
    /// The longest step since the last [`TaskTimer::reset_max`].
    pub max: u32,
    /// Steps measured.
    pub count: u32,
}

impl TaskTimer {
    /// Records one step measured between counter values `start` and `end` (the counter
    /// may wrap once); returns its duration.
    pub fn record(&mut self, start: u32, end: u32) -> u32 {
        let d = end.wrapping_sub(start);
        self.last = d;
        self.max = self.max.max(d);
        self.count = self.count.wrapping_add(1);
        d
    }

    /// Forgets the maximum (e.g. after start-up transients).
    pub fn reset_max(&mut self) {
        self.max = self.last;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_last_and_max_across_counter_wrap() {
        let mut t = TaskTimer::default();
        assert_eq!(t.record(100, 350), 250);
        assert_eq!(t.record(u32::MAX - 9, 90), 100);
        assert_eq!((t.last, t.max, t.count), (100, 250, 2));
    }
}
