//! The action vector's layout, the one place it is spelled: a[0] forward speed, a[1] yaw rate,
//! then per object slot force (x, y, z) and torque (x, y, z) on world axes, every entry in
//! [−1, 1]. The playroom applies it, the batcher checks its length, validation groups its
//! dimensions for Table 1 and the self-prediction maps move two of its entries at a time.

use std::ops::Range;

/// The action vector of a playroom with `slots` object slots.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ActionLayout {
    pub slots: usize,
}

impl ActionLayout {
    /// Forward speed.
    pub const FORWARD: usize = 0;
    /// Yaw rate.
    pub const YAW: usize = 1;
    /// Ego-motion entries before the first slot.
    pub const EGO: usize = 2;
    /// Entries per object slot: force (x, y, z), then torque (x, y, z).
    pub const PER_SLOT: usize = 6;
    /// Where force and torque lie within a slot.
    pub const FORCE: Range<usize> = 0..3;
    pub const TORQUE: Range<usize> = 3..6;

    pub fn new(slots: usize) -> ActionLayout {
        ActionLayout { slots }
    }

    /// The layout of an action of `dim` entries (the slots it has room for).
    pub fn of_dim(dim: usize) -> ActionLayout {
        ActionLayout { slots: dim.saturating_sub(Self::EGO) / Self::PER_SLOT }
    }

    /// Entries of the action vector: 2 + 6 per slot (8 with one object, 14 with two).
    pub fn dim(&self) -> usize {
        Self::EGO + Self::PER_SLOT * self.slots
    }

    /// The entries of slot `slot`.
    pub const fn slot(slot: usize) -> Range<usize> {
        let start = Self::EGO + Self::PER_SLOT * slot;
        start..start + Self::PER_SLOT
    }

    /// Where slot `slot` starts: everything from here on belongs to slots `slot..`.
    pub const fn slot_start(slot: usize) -> usize {
        Self::slot(slot).start
    }

    /// Entry `axis` (0 = x, 1 = y, 2 = z) of the force on slot `slot`.
    pub const fn force(slot: usize, axis: usize) -> usize {
        assert!(axis < 3, "a force has three axes");
        Self::slot_start(slot) + Self::FORCE.start + axis
    }

    /// The force entries of every slot, slot 0 first.
    pub fn force_entries(&self) -> impl Iterator<Item = usize> {
        (0..self.slots).flat_map(|s| Self::FORCE.map(move |j| Self::slot_start(s) + j))
    }

    /// The torque entries of every slot, slot 0 first.
    pub fn torque_entries(&self) -> impl Iterator<Item = usize> {
        (0..self.slots).flat_map(|s| Self::TORQUE.map(move |j| Self::slot_start(s) + j))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_and_two_objects_have_eight_and_fourteen_entries() {
        assert_eq!((ActionLayout::new(1).dim(), ActionLayout::new(2).dim()), (8, 14));
        assert_eq!(ActionLayout::of_dim(14), ActionLayout::new(2));
        assert_eq!(ActionLayout::slot(1), 8..14);
        assert_eq!((ActionLayout::force(0, 0), ActionLayout::force(0, 2), ActionLayout::force(1, 1)), (2, 4, 9));
    }

    #[test]
    fn force_and_torque_entries_cover_every_slot_entry_once() {
        let l = ActionLayout::new(2);
        assert_eq!(l.force_entries().collect::<Vec<_>>(), [2, 3, 4, 8, 9, 10]);
        assert_eq!(l.torque_entries().collect::<Vec<_>>(), [5, 6, 7, 11, 12, 13]);
        assert_eq!(ActionLayout::new(0).force_entries().count(), 0);
    }
}
