//! Fractional order keys: strings that sort between any two others, so a panel can be inserted or
//! moved between two neighbours by writing one row. Keys use the digits `0-9A-Za-z` (ASCII order)
//! and are compared bytewise (`COLLATE "C"` on PostgreSQL). A random tail makes two clients that
//! insert between the same neighbours at the same moment get different keys.

use rand::Rng;

const DIGITS: &[u8] = b"0123456789ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz";
const BASE: usize = DIGITS.len();

fn digit(c: u8) -> Option<usize> {
    DIGITS.iter().position(|d| *d == c)
}

/// Whether `key` is a well-formed order key (non-empty, only key digits, not ending in `0`, which
/// would leave no room below it).
pub fn is_valid(key: &str) -> bool {
    !key.is_empty()
        && key.len() <= 128
        && key.bytes().all(|c| digit(c).is_some())
        && !key.ends_with('0')
}

/// A key strictly between `lo` and `hi` (either may be absent: the start or the end of the list).
/// Returns `None` when `lo >= hi` or either is malformed.
pub fn between(lo: Option<&str>, hi: Option<&str>) -> Option<String> {
    if lo.is_some_and(|k| !is_valid(k)) || hi.is_some_and(|k| !is_valid(k)) {
        return None;
    }
    if let (Some(a), Some(b)) = (lo, hi) {
        if a >= b {
            return None;
        }
    }
    let lo = lo.unwrap_or("").as_bytes();
    let hi = hi.map(str::as_bytes);
    let mut out = Vec::new();
    let mut i = 0;
    // Walk the digits: while lo and hi agree, copy; at the first gap pick a digit in between.
    loop {
        let a = lo.get(i).and_then(|c| digit(*c)).unwrap_or(0);
        let b = match hi {
            Some(h) => h.get(i).and_then(|c| digit(*c)).unwrap_or(BASE),
            None => BASE,
        };
        if b > a + 1 {
            let mid = (a + b) / 2;
            out.push(DIGITS[mid]);
            break;
        }
        out.push(DIGITS[a]);
        if b == a + 1 {
            // No digit fits here: keep lo's digit and continue with no upper bound below it.
            let rest = between_unbounded(&lo[(i + 1).min(lo.len())..]);
            out.extend_from_slice(rest.as_bytes());
            break;
        }
        i += 1;
    }
    Some(with_jitter(out))
}

/// A suffix greater than `lo` (a tail of a key), with no upper bound.
fn between_unbounded(lo: &[u8]) -> String {
    let mut out = Vec::new();
    let mut i = 0;
    loop {
        let a = lo.get(i).and_then(|c| digit(*c)).unwrap_or(0);
        if a + 1 < BASE {
            out.push(DIGITS[(a + BASE) / 2]);
            break;
        }
        out.push(DIGITS[a]);
        i += 1;
    }
    String::from_utf8(out).unwrap_or_default()
}

/// Appends three random digits that keep the key inside its interval: the key was chosen strictly
/// inside (lo, hi), and any extension of it sorts right after it and before hi.
fn with_jitter(mut key: Vec<u8>) -> String {
    let mut rng = rand::thread_rng();
    for _ in 0..3 {
        key.push(DIGITS[rng.gen_range(1..BASE)]);
    }
    // Only key digits were pushed, so the bytes are ASCII.
    String::from_utf8(key).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn keys_sort_between_their_neighbours() {
        let a = between(None, None).unwrap();
        let b = between(Some(&a), None).unwrap();
        let c = between(Some(&a), Some(&b)).unwrap();
        let z = between(None, Some(&a)).unwrap();
        assert!(z < a && a < c && c < b, "{z} {a} {c} {b}");
        assert!([&a, &b, &c, &z].iter().all(|k| is_valid(k)));
        assert_eq!(between(Some(&b), Some(&a)), None);
        assert_eq!(between(Some("a!"), None), None);
    }

    #[test]
    fn repeated_inserts_stay_ordered() {
        // Insert 2,000 times at random places in a list; it must stay strictly sorted.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut keys: Vec<String> = vec![between(None, None).unwrap()];
        for _ in 0..2000 {
            let i = rng.gen_range(0..=keys.len());
            let lo = if i == 0 {
                None
            } else {
                Some(keys[i - 1].as_str())
            };
            let hi = keys.get(i).map(String::as_str);
            let k = between(lo, hi).unwrap();
            assert!(lo.is_none_or(|l| l < k.as_str()) && hi.is_none_or(|h| k.as_str() < h));
            keys.insert(i, k);
        }
        assert!(keys.windows(2).all(|w| w[0] < w[1]));
        // Always inserting at the front or back keeps keys short.
        assert!(keys.iter().all(|k| k.len() < 128));
    }

    #[test]
    fn concurrent_inserts_between_the_same_pair_differ() {
        let a = between(None, None).unwrap();
        let b = between(Some(&a), None).unwrap();
        let keys: std::collections::HashSet<_> = (0..200)
            .map(|_| between(Some(&a), Some(&b)).unwrap())
            .collect();
        assert!(keys.len() >= 198, "only {} distinct keys", keys.len());
    }
}
