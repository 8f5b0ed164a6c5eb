//! Where an actor's scenes and action samples come from: the training seed, the actor id, and
//! where the run stands when this actor process starts (the policy_version of the first weights it
//! takes). An actor restarted — one killed by the user, or all of them when a run is resumed in a
//! later session — goes on into scenes it has not seen, instead of replaying its first ones, and a
//! run is still reproducible from its seed.
//!
//! The three are mixed (splitmix64), not added: with `seed + id`, seed 1's actor 0 saw seed 0's
//! actor 1's scenes, so three "seeds" shared 15 of 16 scene streams. The held-out datasets draw
//! from `evaluation.dataset_seed` directly, never through this mix.

/// splitmix64's finaliser: a bijection on u64 whose outputs for nearby inputs look unrelated.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The seed of an actor's scene stream and action sampling from `policy_version` on.
pub fn scene_seed(training_seed: u64, actor_id: u32, policy_version: u64) -> u64 {
    mix(mix(mix(training_seed) ^ u64::from(actor_id)) ^ policy_version)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_seed_actor_and_start_gets_a_stream_of_its_own() {
        let mut seen = std::collections::HashSet::new();
        for seed in 0..3 {
            for id in 0..16 {
                for version in [0, 1, 1000, 10_553] {
                    assert!(seen.insert(scene_seed(seed, id, version)), "seed {seed} actor {id} version {version} repeats a stream");
                }
            }
        }
        assert_eq!(scene_seed(2, 5, 700), scene_seed(2, 5, 700), "reproducible");
    }
}
