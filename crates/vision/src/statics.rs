//! What is static per camera (a lens's per-pixel geometry, where each pixel
//! reads the scene), built once for every camera of the same key in a
//! process: the runs of a sweep, each with a camera of its own, share it.

use std::sync::{Arc, Mutex};

/// How many keys a [`Shared`] keeps (the most recent ones).
pub const SHARED_KEYS: usize = 4;

/// A process-wide store of values by key, of the last [`SHARED_KEYS`]
/// keys asked for; two keys are the same where `==` says so (a NaN in a
/// key shares nothing).
#[derive(Debug)]
pub struct Shared<K, V> {
    entries: Mutex<Vec<(K, Arc<V>)>>,
}

impl<K: PartialEq, V> Shared<K, V> {
    /// An empty store (for a `static`).
    pub const fn new() -> Self {
        Self { entries: Mutex::new(Vec::new()) }
    }

    /// The value of `key`, made by `make` where the store has none; the
    /// oldest key is dropped beyond [`SHARED_KEYS`]. A poisoned store makes
    /// the value anew without keeping it.
    pub fn get_or_make(&self, key: K, make: impl FnOnce() -> V) -> Arc<V> {
        match self.get_or_try_make(key, || Ok::<V, std::convert::Infallible>(make())) {
            Ok(v) => v,
        }
    }

    /// [`Shared::get_or_make`] with a `make` that can fail: its error is
    /// returned, and nothing is kept for the key.
    pub fn get_or_try_make<E>(&self, key: K, make: impl FnOnce() -> Result<V, E>) -> Result<Arc<V>, E> {
        let Ok(mut entries) = self.entries.lock() else { return make().map(Arc::new) };
        if let Some(k) = entries.iter().position(|(k, _)| *k == key) {
            let e = entries.remove(k);
            let v = e.1.clone();
            entries.push(e);
            return Ok(v);
        }
        let v = Arc::new(make()?);
        if entries.len() == SHARED_KEYS {
            entries.remove(0);
        }
        entries.push((key, v.clone()));
        Ok(v)
    }
}

impl<K: PartialEq, V> Default for Shared<K, V> {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_key_is_made_once_and_the_oldest_goes_first() {
        let s: Shared<u32, u32> = Shared::new();
        let mut made = 0;
        for k in [1, 2, 1, 3, 4, 5, 1, 2] {
            s.get_or_make(k, || {
                made += 1;
                k * 10
            });
        }
        // 1, 2, 3, 4, 5 made once each; 1 kept (asked again before 5
        // dropped the oldest, 2); 2 made again.
        assert_eq!(made, 6);
        assert_eq!(*s.get_or_make(1, || 0), 10);
        assert!(Arc::ptr_eq(&s.get_or_make(4, || 0), &s.get_or_make(4, || 1)));
        // A failed make keeps nothing: the next call makes the value.
        assert_eq!(s.get_or_try_make(9, || Err("no")), Err("no"));
        assert_eq!(*s.get_or_make(9, || 90), 90);
    }
}
