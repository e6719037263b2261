//! Expiry that touches only what is due (pure): a min-heap of the instants at
//! which entries of a map may expire, so that a pass costs a heap operation per
//! entry due rather than a visit of every entry.
//!
//! The rule for the map that owns a [`Deadlines`]:
//!
//! - each entry is queued when it is made, and remembers the instant it is
//!   queued at (`queued_ns`): [`Deadlines::entry`] does both;
//! - an entry's expiry instant never moves earlier than the instant it is queued
//!   at, so updates need not touch the queue.
//!
//! [`Deadlines::expire`] then pops every queued instant before `now_ns` and asks
//! the entry for its true expiry instant: the entry goes if that has passed, and
//! is queued again at it otherwise. A popped instant the entry no longer carries
//! is stale (the entry was queued again, or removed and made anew) and is
//! skipped. Under the rule a pass removes exactly the entries a scan of the
//! whole map would; an entry whose expiry moved earlier anyway goes at the
//! first pass after its queued instant instead. A live entry is popped about
//! once per timeout.

use std::cmp::Reverse;
use std::collections::hash_map::Entry;
use std::collections::{BinaryHeap, HashMap};
use std::hash::{BuildHasher, Hash};

/// Stale instants [`Deadlines::compact`] lets stand beyond twice the map's size.
const COMPACT_SLACK: usize = 1024;

/// Queued expiry instants of the keys of one map, soonest first.
#[derive(Debug, Clone)]
pub struct Deadlines<K> {
    heap: BinaryHeap<Reverse<(i64, K)>>,
}

impl<K: Ord> Default for Deadlines<K> {
    fn default() -> Self {
        Self {
            heap: BinaryHeap::new(),
        }
    }
}

impl<K: Ord + Clone + Hash + Eq> Deadlines<K> {
    /// Queues `key` to be looked at once `now_ns` passes `due_ns`.
    pub fn schedule(&mut self, key: K, due_ns: i64) {
        self.heap.push(Reverse((due_ns, key)));
    }

    /// The value of `key` in `map`. A new one is made by `make` from the
    /// instant it is queued at, `due_ns`, and queued there: the one place an
    /// entry and its queued instant are made together.
    pub fn entry<'m, V, S: BuildHasher>(
        &mut self,
        map: &'m mut HashMap<K, V, S>,
        key: &K,
        due_ns: i64,
        make: impl FnOnce(i64) -> V,
    ) -> &'m mut V {
        match map.entry(key.clone()) {
            Entry::Occupied(e) => e.into_mut(),
            Entry::Vacant(e) => {
                self.heap.push(Reverse((due_ns, key.clone())));
                e.insert(make(due_ns))
            }
        }
    }

    /// Queued instants, stale ones included.
    #[must_use]
    pub fn len(&self) -> usize {
        self.heap.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }

    /// Drops the stale instants once they outnumber the live ones, so that
    /// entries removed from `map` other than by [`Deadlines::expire`] (the
    /// grouper's eviction) cannot make the queue grow without bound. It costs
    /// a pass over the queue, once per as many removals as there are entries.
    pub fn compact<V, S: BuildHasher>(
        &mut self,
        map: &HashMap<K, V, S>,
        queued_ns: impl Fn(&V) -> i64,
    ) {
        if self.heap.len() <= 2 * map.len() + COMPACT_SLACK {
            return;
        }
        self.heap
            .retain(|Reverse((due, key))| map.get(key).is_some_and(|v| queued_ns(v) == *due));
    }

    /// Whether an instant before `now_ns` is queued (maybe a stale one).
    #[must_use]
    pub fn any_due(&self, now_ns: i64) -> bool {
        self.heap
            .peek()
            .is_some_and(|Reverse((due, _))| *due < now_ns)
    }

    /// Removes from `map` every entry whose expiry instant is before `now_ns`,
    /// handing each to `removed`, but stops after `max_removed`: then
    /// [`Deadlines::any_due`] says whether more may be due.
    ///
    /// - `queued_ns` is where an entry keeps the instant it is queued at;
    /// - `expires_at_ns` is an entry's true expiry instant (it lives while
    ///   `now_ns` is at most that), or `None` if it is to go at once.
    pub fn expire<V, S: BuildHasher>(
        &mut self,
        map: &mut HashMap<K, V, S>,
        now_ns: i64,
        max_removed: usize,
        queued_ns: impl Fn(&mut V) -> &mut i64,
        mut expires_at_ns: impl FnMut(&K, &V) -> Option<i64>,
        mut removed: impl FnMut(K, V),
    ) {
        let mut n = 0;
        while n < max_removed && self.any_due(now_ns) {
            let Some(Reverse((due, key))) = self.heap.pop() else {
                break;
            };
            let Entry::Occupied(mut entry) = map.entry(key) else {
                continue;
            };
            if *queued_ns(entry.get_mut()) != due {
                continue;
            }
            match expires_at_ns(entry.key(), entry.get()) {
                Some(at_ns) if at_ns >= now_ns => {
                    *queued_ns(entry.get_mut()) = at_ns;
                    self.heap.push(Reverse((at_ns, entry.key().clone())));
                }
                _ => {
                    let (key, value) = entry.remove_entry();
                    removed(key, value);
                    n += 1;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[derive(Debug)]
    struct Entry {
        last_ns: i64,
        queued_ns: i64,
    }

    const TIMEOUT_NS: i64 = 100;

    fn queued(e: &mut Entry) -> &mut i64 {
        &mut e.queued_ns
    }

    /// A map of `keys`, each last active at 0 and queued at `queued_ns`.
    fn queued_map(
        keys: std::ops::Range<u32>,
        queued_ns: i64,
    ) -> (HashMap<u32, Entry>, Deadlines<u32>) {
        let mut map = HashMap::new();
        let mut deadlines = Deadlines::default();
        for key in keys {
            deadlines.schedule(key, queued_ns);
            map.insert(
                key,
                Entry {
                    last_ns: 0,
                    queued_ns,
                },
            );
        }
        (map, deadlines)
    }

    #[test]
    fn a_pass_removes_exactly_what_a_scan_of_the_map_would() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut map: HashMap<u32, Entry> = HashMap::new();
        let mut reference: HashMap<u32, i64> = HashMap::new();
        let mut deadlines = Deadlines::default();
        let mut now_ns = 0_i64;
        for _ in 0..20_000 {
            now_ns += rng.random_range(0..5);
            let key = rng.random_range(0..300_u32);
            if rng.random_bool(0.9) {
                // Activity: made, or its expiry moves later.
                map.entry(key)
                    .and_modify(|e| e.last_ns = now_ns)
                    .or_insert_with(|| {
                        deadlines.schedule(key, i64::MIN);
                        Entry {
                            last_ns: now_ns,
                            queued_ns: i64::MIN,
                        }
                    });
                reference.insert(key, now_ns);
            } else {
                let mut gone = Vec::new();
                deadlines.expire(
                    &mut map,
                    now_ns,
                    usize::MAX,
                    queued,
                    |_, e| Some(e.last_ns + TIMEOUT_NS),
                    |k, _| gone.push(k),
                );
                let mut expected: Vec<u32> = reference
                    .iter()
                    .filter(|(_, &last)| now_ns - last > TIMEOUT_NS)
                    .map(|(&k, _)| k)
                    .collect();
                reference.retain(|_, last| now_ns - *last <= TIMEOUT_NS);
                gone.sort_unstable();
                expected.sort_unstable();
                assert_eq!(gone, expected, "at {now_ns}");
                assert_eq!(map.len(), reference.len());
            }
        }
    }

    #[test]
    fn a_live_entry_is_looked_at_about_once_per_timeout_not_once_per_pass() {
        let (mut map, mut deadlines) = queued_map(0..1000, i64::MIN);
        let mut looked = 0_u32;
        for now_ns in 0..1000 {
            for e in map.values_mut() {
                e.last_ns = now_ns;
            }
            deadlines.expire(
                &mut map,
                now_ns,
                usize::MAX,
                queued,
                |_, e| {
                    looked += 1;
                    Some(e.last_ns + TIMEOUT_NS)
                },
                |_, _| panic!("every entry is live"),
            );
        }
        // A full scan would look 1,000,000 times; each entry is looked at once
        // to leave `i64::MIN` and then once per timeout.
        assert!(looked <= 1000 * (1 + 1000 / 100), "looked {looked} times");
        assert_eq!(deadlines.len(), 1000);
    }

    #[test]
    fn a_pass_with_a_budget_stops_there_and_the_next_goes_on() {
        let (mut map, mut deadlines) = queued_map(0..10, 100);
        let mut gone = Vec::new();
        let by_last = |_: &u32, e: &Entry| Some(e.last_ns + TIMEOUT_NS);
        deadlines.expire(&mut map, 500, 4, queued, by_last, |k, _| gone.push(k));
        assert_eq!(gone.len(), 4);
        assert!(deadlines.any_due(500));
        deadlines.expire(&mut map, 500, 4, queued, by_last, |k, _| gone.push(k));
        deadlines.expire(&mut map, 500, 4, queued, by_last, |k, _| gone.push(k));
        assert!(!deadlines.any_due(500));
        gone.sort_unstable();
        assert_eq!(gone, (0..10).collect::<Vec<u32>>());
        assert!(map.is_empty());
    }

    #[test]
    fn an_entry_is_queued_once_when_made_and_not_when_found() {
        let mut map: HashMap<u32, Entry> = HashMap::new();
        let mut deadlines = Deadlines::default();
        let make = |queued_ns| Entry {
            last_ns: 0,
            queued_ns,
        };
        assert_eq!(deadlines.entry(&mut map, &7, 50, make).queued_ns, 50);
        assert_eq!(deadlines.entry(&mut map, &7, 90, make).queued_ns, 50);
        assert_eq!(deadlines.len(), 1);
        let mut gone = Vec::new();
        deadlines.expire(
            &mut map,
            60,
            usize::MAX,
            queued,
            |_, _| None,
            |k, _| gone.push(k),
        );
        assert_eq!(gone, vec![7]);
    }

    #[test]
    fn compaction_keeps_exactly_the_live_instants() {
        let (mut map, mut deadlines) = queued_map(0..5000, 100);
        // Removed out of band, as the grouper's eviction does.
        map.retain(|k, _| k % 10 == 0);
        deadlines.compact(&map, |e| e.queued_ns);
        assert_eq!(deadlines.len(), 500);
        let mut gone = Vec::new();
        deadlines.expire(
            &mut map,
            10_000,
            usize::MAX,
            queued,
            |_, e| Some(e.last_ns + TIMEOUT_NS),
            |k, _| gone.push(k),
        );
        assert_eq!(gone.len(), 500);
        assert!(map.is_empty() && deadlines.is_empty());
    }

    #[test]
    fn a_stale_instant_of_a_removed_and_remade_entry_is_skipped() {
        let mut map: HashMap<u32, Entry> = HashMap::new();
        let mut deadlines = Deadlines::default();
        deadlines.schedule(1, 50);
        map.insert(
            1,
            Entry {
                last_ns: 0,
                queued_ns: 50,
            },
        );
        // Removed out of band (as the grouper's eviction does), made anew later.
        map.remove(&1);
        deadlines.schedule(1, 500);
        map.insert(
            1,
            Entry {
                last_ns: 400,
                queued_ns: 500,
            },
        );
        let mut gone = Vec::new();
        deadlines.expire(
            &mut map,
            200,
            usize::MAX,
            queued,
            |_, e| Some(e.last_ns + TIMEOUT_NS),
            |k, _| gone.push(k),
        );
        assert!(gone.is_empty());
        assert!(map.contains_key(&1));
        assert_eq!(deadlines.len(), 1, "the stale instant is gone");
    }
}
