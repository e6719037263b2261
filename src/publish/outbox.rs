//! One WebSocket client's pending messages (pure): latest state per key, in
//! first-queued order, with a count of what was superseded or lost, so that a slow
//! client gets the newest state of every vessel and is told what it missed instead
//! of stalling anybody else.
//!
//! Time is passed in (`now`), so the stall rule is tested without sleeping.

use std::collections::{HashMap, VecDeque};
use std::hash::Hash;
use std::time::{Duration, Instant};

/// Why a client missed messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MissedReason {
    /// A newer message about the same vessel replaced a queued one.
    Coalesced,
    /// The client fell behind the fan-out and lost messages it never saw.
    Lagged,
}

impl MissedReason {
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Coalesced => "coalesced",
            Self::Lagged => "lagged",
        }
    }
}

/// What to send next.
#[derive(Debug, Clone, PartialEq)]
pub enum Next<M> {
    /// Tell the client it missed `count` messages (before the messages that follow).
    Missed {
        count: u64,
        reason: MissedReason,
    },
    Message(M),
}

/// What [`Outbox::push`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pushed {
    Queued,
    /// Replaced an older queued message with the same key.
    Coalesced,
    /// The outbox already holds its maximum of distinct keys; the client should be
    /// disconnected.
    Full,
}

/// A bounded, coalescing queue.
#[derive(Debug)]
pub struct Outbox<K, M> {
    order: VecDeque<K>,
    pending: HashMap<K, M>,
    max_pending: usize,
    missed_coalesced: u64,
    missed_lagged: u64,
    /// Since when messages have been waiting without one being taken.
    waiting_since: Option<Instant>,
}

impl<K: Hash + Eq + Clone, M> Outbox<K, M> {
    #[must_use]
    pub fn new(max_pending: usize) -> Self {
        Self {
            order: VecDeque::new(),
            pending: HashMap::new(),
            max_pending: max_pending.max(1),
            missed_coalesced: 0,
            missed_lagged: 0,
            waiting_since: None,
        }
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.pending.len()
    }

    /// Nothing to send, not even a missed marker.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.pending.is_empty() && self.missed_coalesced == 0 && self.missed_lagged == 0
    }

    /// Queues `message` under `key`, replacing a queued message with that key.
    pub fn push(&mut self, key: K, message: M, now: Instant) -> Pushed {
        if self.is_empty() {
            self.waiting_since = Some(now);
        }
        if let Some(slot) = self.pending.get_mut(&key) {
            *slot = message;
            self.missed_coalesced += 1;
            return Pushed::Coalesced;
        }
        if self.pending.len() >= self.max_pending {
            return Pushed::Full;
        }
        self.order.push_back(key.clone());
        self.pending.insert(key, message);
        Pushed::Queued
    }

    /// Records `n` messages lost before they reached this outbox.
    pub fn lagged(&mut self, n: u64, now: Instant) {
        if self.is_empty() {
            self.waiting_since = Some(now);
        }
        self.missed_lagged += n;
    }

    /// Drops everything queued (it is about to be superseded by a snapshot),
    /// counting it as coalesced.
    pub fn clear_superseded(&mut self) {
        self.missed_coalesced += self.pending.len() as u64;
        self.pending.clear();
        self.order.clear();
    }

    /// The next thing to send: a missed marker first when anything was missed.
    pub fn pop(&mut self, now: Instant) -> Option<Next<M>> {
        let next = if self.missed_lagged > 0 {
            Some(Next::Missed {
                count: std::mem::take(&mut self.missed_lagged),
                reason: MissedReason::Lagged,
            })
        } else if self.missed_coalesced > 0 {
            Some(Next::Missed {
                count: std::mem::take(&mut self.missed_coalesced),
                reason: MissedReason::Coalesced,
            })
        } else {
            loop {
                let key = self.order.pop_front()?;
                if let Some(m) = self.pending.remove(&key) {
                    break Some(Next::Message(m));
                }
            }
        };
        self.waiting_since = if self.is_empty() { None } else { Some(now) };
        next
    }

    /// Whether messages have waited longer than `max_stall` without one being
    /// taken: the client is not reading.
    #[must_use]
    pub fn is_stalled(&self, now: Instant, max_stall: Duration) -> bool {
        self.waiting_since
            .is_some_and(|since| now.saturating_duration_since(since) > max_stall)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drain(outbox: &mut Outbox<&'static str, u32>, now: Instant) -> Vec<Next<u32>> {
        std::iter::from_fn(|| outbox.pop(now)).collect()
    }

    #[test]
    fn a_fast_client_gets_every_message_in_order() {
        let now = Instant::now();
        let mut o = Outbox::new(8);
        assert_eq!(o.push("a", 1, now), Pushed::Queued);
        assert_eq!(o.push("b", 2, now), Pushed::Queued);
        assert_eq!(drain(&mut o, now), vec![Next::Message(1), Next::Message(2)]);
        assert!(o.is_empty());
    }

    #[test]
    fn a_slow_client_gets_the_latest_per_key_after_a_missed_marker() {
        let now = Instant::now();
        let mut o = Outbox::new(8);
        o.push("a", 1, now);
        o.push("b", 2, now);
        assert_eq!(o.push("a", 3, now), Pushed::Coalesced);
        assert_eq!(
            drain(&mut o, now),
            vec![
                Next::Missed {
                    count: 1,
                    reason: MissedReason::Coalesced
                },
                Next::Message(3),
                Next::Message(2),
            ]
        );
    }

    #[test]
    fn lag_is_reported_before_coalescing() {
        let now = Instant::now();
        let mut o = Outbox::new(8);
        o.push("a", 1, now);
        o.push("a", 2, now);
        o.lagged(40, now);
        let got = drain(&mut o, now);
        assert_eq!(
            got[0],
            Next::Missed {
                count: 40,
                reason: MissedReason::Lagged
            }
        );
        assert_eq!(
            got[1],
            Next::Missed {
                count: 1,
                reason: MissedReason::Coalesced
            }
        );
        assert_eq!(got[2], Next::Message(2));
    }

    #[test]
    fn the_outbox_is_bounded_in_distinct_keys() {
        let now = Instant::now();
        let mut o = Outbox::new(2);
        o.push("a", 1, now);
        o.push("b", 1, now);
        assert_eq!(o.push("c", 1, now), Pushed::Full);
        assert_eq!(o.push("a", 2, now), Pushed::Coalesced);
        assert_eq!(o.len(), 2);
    }

    #[test]
    fn a_client_that_takes_nothing_is_stalled_after_the_bound() {
        let t0 = Instant::now();
        let bound = Duration::from_secs(5);
        let mut o = Outbox::new(8);
        assert!(
            !o.is_stalled(t0 + bound * 10, bound),
            "empty is never stalled"
        );
        o.push("a", 1, t0);
        o.push("b", 1, t0);
        assert!(!o.is_stalled(t0 + bound, bound));
        // Taking one message is progress: the clock restarts.
        o.pop(t0 + bound);
        assert!(!o.is_stalled(t0 + bound + bound, bound));
        assert!(o.is_stalled(t0 + bound * 2 + Duration::from_millis(1), bound));
        o.pop(t0 + bound * 3);
        assert!(o.is_empty());
        assert!(!o.is_stalled(t0 + bound * 10, bound));
    }

    #[test]
    fn superseded_messages_are_counted_as_missed() {
        let now = Instant::now();
        let mut o = Outbox::new(8);
        o.push("a", 1, now);
        o.push("b", 1, now);
        o.clear_superseded();
        assert_eq!(
            drain(&mut o, now),
            vec![Next::Missed {
                count: 2,
                reason: MissedReason::Coalesced
            }]
        );
    }
}
