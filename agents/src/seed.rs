//! Derived seeds: every random draw comes from a generator seeded by
//! `derive_seed(&[scenario, cell, seed, component])`, so that components never share a stream
//! and the same inputs give the same bits on every machine.

/// Hashes the parts (FNV-1a over their bytes, separated, then a SplitMix64 finaliser) into a seed.
pub fn derive_seed(parts: &[&str]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for part in parts {
        for b in part.as_bytes().iter().chain(std::iter::once(&0xffu8)) {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    splitmix64(h)
}

/// One SplitMix64 step: a bijective mix with good avalanche, used to decorrelate seeds.
pub fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_seeds_are_stable_and_component_specific() {
        let a = derive_seed(&["paper", "cell0", "1", "env"]);
        assert_eq!(a, derive_seed(&["paper", "cell0", "1", "env"]));
        assert_ne!(a, derive_seed(&["paper", "cell0", "1", "noise"]));
        assert_ne!(a, derive_seed(&["paper", "cell0", "2", "env"]));
        // Separators matter: ("ab","c") is not ("a","bc").
        assert_ne!(derive_seed(&["ab", "c"]), derive_seed(&["a", "bc"]));
    }
}
