//! perpetua: warnings about what the wire brought, at most one a second
//! from each place that warns. Anyone who reaches a participant's ports
//! can send it garbage at line rate; a warning for each datagram would
//! flood the log and cost more than dropping the datagram.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

/// One warning site's state: when it last spoke, and what it held back since.
#[doc(hidden)]
pub struct WarnSite {
  last_second: AtomicU64,
  suppressed: AtomicU64,
}

impl WarnSite {
  #[doc(hidden)]
  pub const fn new() -> Self {
    Self { last_second: AtomicU64::new(0), suppressed: AtomicU64::new(0) }
  }

  /// `Some(held back since the last one)` if this site may warn now.
  #[doc(hidden)]
  pub fn admit(&self) -> Option<u64> {
    let now = SystemTime::now().duration_since(UNIX_EPOCH).map_or(1, |d| d.as_secs().max(1));
    let last = self.last_second.load(Ordering::Relaxed);
    if last != now
      && self.last_second.compare_exchange(last, now, Ordering::Relaxed, Ordering::Relaxed).is_ok()
    {
      Some(self.suppressed.swap(0, Ordering::Relaxed))
    } else {
      self.suppressed.fetch_add(1, Ordering::Relaxed);
      None
    }
  }
}

impl Default for WarnSite {
  fn default() -> Self {
    Self::new()
  }
}

/// `log::warn!`, at most once a second from this place, saying how many
/// were held back.
#[macro_export]
#[doc(hidden)]
macro_rules! warn_limited {
  ($($arg:tt)+) => {{
    static SITE: $crate::log_limited::WarnSite = $crate::log_limited::WarnSite::new();
    if let Some(held_back) = SITE.admit() {
      if held_back == 0 {
        log::warn!($($arg)+);
      } else {
        log::warn!("{} ({} more like it held back)", format_args!($($arg)+), held_back);
      }
    }
  }};
}

#[cfg(test)]
mod tests {
  use super::WarnSite;

  #[test]
  fn a_site_speaks_once_a_second_and_counts_the_rest() {
    let site = WarnSite::new();
    assert_eq!(site.admit(), Some(0));
    for _ in 0..1000 {
      assert_eq!(site.admit(), None);
    }
  }
}
