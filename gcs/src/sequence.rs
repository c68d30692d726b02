//! Frames lost on a link, from the sender's sequence numbers: what the
//! router counts per endpoint and a record counts for the vehicle.

/// Frames lost from one sender, counted from its sequence numbers (modulo
/// 256). A duplicate (the same number again) or a late frame (up to 127
/// behind) is no loss; a late frame that had been counted lost is taken
/// back. A jump of more than 128 ahead is read as a late frame too.
#[derive(Clone, Debug, Default)]
pub struct SequenceLoss {
    last: Option<u8>,
    /// Numbers skipped and not yet seen, within the last 128.
    missing: [u64; 4],
    lost: u64,
}

impl SequenceLoss {
    fn mark(&mut self, seq: u8, missing: bool) -> bool {
        let (word, bit) = (seq as usize / 64, 1u64 << (seq % 64));
        let was = self.missing[word] & bit != 0;
        if missing {
            self.missing[word] |= bit;
        } else {
            self.missing[word] &= !bit;
        }
        was
    }

    pub fn see(&mut self, seq: u8) {
        let Some(last) = self.last else {
            self.last = Some(seq);
            return;
        };
        let ahead = seq.wrapping_sub(last);
        if ahead == 0 {
            return;
        }
        if ahead > 128 {
            if self.mark(seq, false) {
                self.lost -= 1;
            }
            return;
        }
        for k in 1..ahead {
            self.mark(last.wrapping_add(k), true);
        }
        self.mark(seq, false);
        self.lost += u64::from(ahead - 1);
        self.last = Some(seq);
    }

    /// Forget the sender's position: after frames this side did not see,
    /// the next number says nothing about the link.
    pub fn restart(&mut self) {
        self.last = None;
        self.missing = [0; 4];
    }

    pub fn lost(&self) -> u64 {
        self.lost
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lost(seqs: impl IntoIterator<Item = u8>) -> u64 {
        let mut l = SequenceLoss::default();
        for s in seqs {
            l.see(s);
        }
        l.lost()
    }

    #[test]
    fn sequence_loss_counts_frames_skipped_across_the_wrap() {
        assert_eq!(lost((0..=255).chain(0..=255).chain(0..10)), 0);
        assert_eq!(lost([250, 251, 253, 2, 3]), 1 + 4);
        // 128 ahead is a loss of 127; further ahead reads as a late frame.
        assert_eq!(lost([0, 128]), 127);
        assert_eq!(lost([0, 129, 1]), 0);
    }

    #[test]
    fn duplicates_and_reordered_frames_are_no_loss() {
        assert_eq!(lost([1, 2, 2, 3, 3, 3, 4]), 0);
        // 5 comes after 6 and 7: counted lost at 6, taken back when it comes.
        assert_eq!(lost([3, 4, 6, 7, 5, 8]), 0);
        // A late duplicate of a frame already seen changes nothing.
        assert_eq!(lost([3, 4, 5, 6, 4, 7]), 0);
        // 10 and 11 never come: 2 lost, whatever arrives late around them.
        assert_eq!(lost([8, 9, 13, 12, 14, 9, 15]), 2);
        // Late across the wrap.
        assert_eq!(lost([254, 0, 1, 255, 2]), 0);
    }

    #[test]
    fn after_a_restart_the_next_number_is_no_loss() {
        let mut l = SequenceLoss::default();
        for s in [1, 2, 4] {
            l.see(s);
        }
        l.restart();
        for s in [90, 91] {
            l.see(s);
        }
        assert_eq!(l.lost(), 1);
    }
}
