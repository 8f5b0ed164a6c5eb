//! What the playroom does with an action vector (its layout is `protocol::wire::ActionLayout`):
//! clamping, the slot assignment, and the masked action.

use protocol::wire::ActionLayout;

/// Clamp every entry into [−1, 1]; NaN becomes 0 so a bad policy output cannot poison physics.
pub fn clamp_action(action: &[f32]) -> Vec<f32> {
    action.iter().map(|&a| if a.is_nan() { 0.0 } else { a.clamp(-1.0, 1.0) }).collect()
}

/// Order actionable objects into slots: by pixel centroid, x ascending (leftmost first), ties
/// broken by y descending (lower first: y grows downwards). `actionable` holds (object index,
/// centroid); the result holds object indices, slot 0 first.
pub fn assign_slots(actionable: &[(usize, [f32; 2])]) -> Vec<usize> {
    let mut sorted = actionable.to_vec();
    sorted.sort_by(|a, b| a.1[0].total_cmp(&b.1[0]).then(b.1[1].total_cmp(&a.1[1])).then(a.0.cmp(&b.0)));
    sorted.into_iter().map(|(i, _)| i).collect()
}

/// The masked action (code: `action_post`): a copy of the clamped action with the slots from
/// `filled_slots` on zeroed (they hold no actionable object, so their forces reached nothing),
/// and the forward speed zeroed when the move was blocked. The yaw rate stays: turning is never
/// blocked, so the turn the action asked for is the turn that happened.
pub fn masked_action(clamped: &[f32], filled_slots: usize, blocked: bool) -> Vec<f32> {
    let mut masked = clamped.to_vec();
    if blocked {
        masked[ActionLayout::FORWARD] = 0.0;
    }
    for v in masked.iter_mut().skip(ActionLayout::slot_start(filled_slots)) {
        *v = 0.0;
    }
    masked
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_go_left_to_right_then_bottom_to_top() {
        assert_eq!(assign_slots(&[(0, [30.0, 5.0]), (1, [10.0, 20.0])]), vec![1, 0]);
        assert_eq!(assign_slots(&[(0, [10.0, 5.0]), (1, [10.0, 20.0])]), vec![1, 0]);
        assert_eq!(assign_slots(&[]), Vec::<usize>::new());
    }

    #[test]
    fn mask_zeroes_empty_slots_and_blocked_motion_only() {
        let a: Vec<f32> = (0..14).map(|i| 0.05 * (i as f32 + 1.0)).collect();
        let m = masked_action(&a, 1, false);
        assert_eq!(&m[..8], &a[..8]);
        assert!(m[8..].iter().all(|&v| v == 0.0));
        let m = masked_action(&a, 0, true);
        assert_eq!(m[0], 0.0);
        assert_eq!(m[1], a[1]);
        assert!(m[2..].iter().all(|&v| v == 0.0));
        assert_eq!(masked_action(&a, 2, false), a);
    }

    #[test]
    fn clamp_bounds_everything() {
        assert_eq!(clamp_action(&[2.0, -3.0, f32::NAN, 0.5]), vec![1.0, -1.0, 0.0, 0.5]);
    }
}
