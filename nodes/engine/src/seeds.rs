//! Seed derivation: every random stream of an episode is seeded from
//! (experiment seed, algorithm, start set, component), so an episode's
//! result does not depend on which other episodes run, in what order or
//! on how many threads.
//!
//! The derivation is SplitMix64 (Steele, Lea & Flood 2014) folded over the
//! words: the experiment seed; the FNV-1a hash of the algorithm's name;
//! each start way-point's dense cell index; the component code
//! (`0x1_0000_0000 + uav` for a UAV's physics noise, `0x2_0000_0000 + uav`
//! for its agent). Each stream is then a ChaCha8 generator seeded with
//! `seed_from_u64(derived)`.

use perpetua_agent::Algorithm;
use perpetua_world::{Cell, Grid};

/// A consumer of random numbers within an episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Component {
    /// A UAV's physics noise.
    Physics(usize),
    /// A UAV's agent (exploration, tie-breaking).
    Agent(usize),
}

impl Component {
    fn code(self) -> u64 {
        match self {
            Component::Physics(uav) => 0x1_0000_0000 + uav as u64,
            Component::Agent(uav) => 0x2_0000_0000 + uav as u64,
        }
    }
}

/// SplitMix64's output function applied to `x + golden gamma`.
pub fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn fnv1a(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// The seed of one component's stream in one episode.
pub fn stream_seed(
    seed: u64,
    algorithm: Algorithm,
    grid: &Grid,
    starts: &[Cell],
    component: Component,
) -> u64 {
    stream_seed_labelled(seed, algorithm.name(), grid, starts, component)
}

/// As [`stream_seed`] with any name in place of the algorithm's: the
/// label of an episode whose decisions come from outside (the Python
/// environment's `seed_label`).
pub fn stream_seed_labelled(
    seed: u64,
    label: &str,
    grid: &Grid,
    starts: &[Cell],
    component: Component,
) -> u64 {
    let mut h = splitmix64(seed);
    h = splitmix64(h ^ fnv1a(label));
    for &c in starts {
        h = splitmix64(h ^ grid.cell_index(c));
    }
    splitmix64(h ^ component.code())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_differ_by_every_input_and_are_stable() {
        let g = Grid { origin: [0.0; 3], size: [2, 2, 2], spacing: 1.0 };
        let s = [Cell::new(0, 0, 0), Cell::new(1, 1, 1)];
        let base = stream_seed(1, Algorithm::Q, &g, &s, Component::Agent(0));
        assert_eq!(base, stream_seed(1, Algorithm::Q, &g, &s, Component::Agent(0)));
        assert_ne!(base, stream_seed(2, Algorithm::Q, &g, &s, Component::Agent(0)));
        assert_ne!(base, stream_seed(1, Algorithm::QHtn, &g, &s, Component::Agent(0)));
        assert_ne!(base, stream_seed(1, Algorithm::Q, &g, &[s[1], s[0]], Component::Agent(0)));
        assert_ne!(base, stream_seed(1, Algorithm::Q, &g, &s, Component::Agent(1)));
        assert_ne!(base, stream_seed(1, Algorithm::Q, &g, &s, Component::Physics(0)));
        // SplitMix64's published first output for seed 0.
        assert_eq!(splitmix64(0), 0xE220_A839_7B1D_CDAF);
    }
}
