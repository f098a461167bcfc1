//! Results kept for retrieval by id: in memory only, each deleted once its lifetime
//! has passed (or when its owner deletes it). Ids are 128 random bits, as 32 hex
//! digits, from `rand`'s thread generator (ChaCha12, seeded by the operating system):
//! unguessable, so an id is the key to its result.

use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// One estimate's files (name, bytes) and `result.json`.
#[derive(Debug)]
pub(crate) struct Stored {
    pub result: serde_json::Value,
    pub files: Vec<(String, Vec<u8>)>,
    expires: Instant,
}

/// The live results.
#[derive(Debug)]
pub(crate) struct Store {
    ttl: Duration,
    results: Mutex<HashMap<String, Stored>>,
}

/// A new id: 128 random bits, hex.
pub(crate) fn new_id() -> String {
    let bits: u128 = rand::random();
    format!("{bits:032x}")
}

impl Store {
    pub(crate) fn new(ttl: Duration) -> Self {
        Self { ttl, results: Mutex::new(HashMap::new()) }
    }

    /// The lifetime of a kept result.
    pub(crate) fn ttl(&self) -> Duration {
        self.ttl
    }

    /// Keeps `result` and `files` under a new id, returned.
    pub(crate) fn insert(&self, result: serde_json::Value, files: Vec<(String, Vec<u8>)>) -> String {
        let id = new_id();
        let stored = Stored { result, files, expires: Instant::now() + self.ttl };
        if let Ok(mut m) = self.results.lock() {
            Self::sweep_locked(&mut m);
            m.insert(id.clone(), stored);
        }
        id
    }

    /// What `read` makes of the live result under `id`, if there is one.
    pub(crate) fn with<T>(&self, id: &str, read: impl FnOnce(&Stored) -> T) -> Option<T> {
        let mut m = self.results.lock().ok()?;
        Self::sweep_locked(&mut m);
        m.get(id).map(read)
    }

    /// Deletes the result under `id`; whether there was one.
    pub(crate) fn remove(&self, id: &str) -> bool {
        self.results.lock().is_ok_and(|mut m| m.remove(id).is_some())
    }

    /// Deletes every expired result.
    pub(crate) fn sweep(&self) {
        if let Ok(mut m) = self.results.lock() {
            Self::sweep_locked(&mut m);
        }
    }

    /// Live results.
    pub(crate) fn len(&self) -> usize {
        self.results.lock().map_or(0, |m| m.len())
    }

    fn sweep_locked(m: &mut HashMap<String, Stored>) {
        let now = Instant::now();
        m.retain(|_, s| s.expires > now);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_128_bit_hex_and_distinct() {
        let ids: std::collections::HashSet<String> = (0..1000).map(|_| new_id()).collect();
        assert_eq!(ids.len(), 1000);
        assert!(ids.iter().all(|i| i.len() == 32 && i.chars().all(|c| c.is_ascii_hexdigit())));
    }

    #[test]
    fn a_result_is_gone_once_expired_or_deleted() {
        let store = Store::new(Duration::from_millis(50));
        let id = store.insert(serde_json::json!({"height_m": 1.7}), vec![("a".into(), vec![1])]);
        assert_eq!(store.with(&id, |s| s.files.len()), Some(1));
        std::thread::sleep(Duration::from_millis(80));
        assert!(store.with(&id, |_| ()).is_none(), "expired");
        assert_eq!(store.len(), 0, "and deleted");
        let id = store.insert(serde_json::json!({}), vec![]);
        assert!(store.remove(&id));
        assert!(!store.remove(&id));
    }
}
