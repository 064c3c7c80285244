//! Waiting for events, not sleeping: the command-line tools (launch, the
//! DDS engine, record, replay, the episode watcher) wait on one mio poll
//! for a child's exit (its pidfd), a stop request (SIGINT or SIGTERM),
//! DDS samples (a reader's readiness), a child's word that it is ready,
//! or a deadline, whichever comes first.

use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::process::Child;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use anyhow::Context as _;
use mio::unix::SourceFd;
use mio::{Interest, Poll, Token, Waker};

/// The token of a stop request in [`Events::wait`]'s answer.
pub const STOP: usize = usize::MAX;

/// Set by SIGINT or SIGTERM once [`stop_on_signals`] has run.
static STOP_REQUESTED: AtomicBool = AtomicBool::new(false);

/// The wakers of the live [`Events`], woken by a stop request.
fn wakers() -> &'static Mutex<Vec<Arc<Waker>>> {
    static WAKERS: OnceLock<Mutex<Vec<Arc<Waker>>>> = OnceLock::new();
    WAKERS.get_or_init(|| Mutex::new(Vec::new()))
}

/// Makes SIGINT and SIGTERM a stop request: the flag returned is set, and
/// every [`Events::wait`] returns [`STOP`]. Installed once a process; later
/// calls return the same flag.
pub fn stop_on_signals() -> anyhow::Result<&'static AtomicBool> {
    static INSTALLED: OnceLock<Result<(), String>> = OnceLock::new();
    INSTALLED
        .get_or_init(|| {
            ctrlc::set_handler(|| {
                STOP_REQUESTED.store(true, Ordering::SeqCst);
                for waker in wakers().lock().unwrap_or_else(|e| e.into_inner()).iter() {
                    let _ = waker.wake();
                }
            })
            .map_err(|e| e.to_string())
        })
        .clone()
        .map_err(anyhow::Error::msg)
        .context("installing the SIGINT and SIGTERM handler")?;
    Ok(&STOP_REQUESTED)
}

/// Whether a stop has been requested.
pub fn stop_requested() -> bool {
    STOP_REQUESTED.load(Ordering::SeqCst)
}

/// A poll of the things a tool waits for.
pub struct Events {
    poll: Poll,
    events: mio::Events,
    waker: Arc<Waker>,
}

/// A child's exit as a readable file descriptor (Linux's pidfd): watched
/// while this value lives.
pub struct ChildExit {
    _fd: OwnedFd,
}

impl Events {
    /// An empty poll, woken by stop requests.
    pub fn new() -> io::Result<Self> {
        let poll = Poll::new()?;
        let waker = Arc::new(Waker::new(poll.registry(), Token(STOP))?);
        wakers().lock().unwrap_or_else(|e| e.into_inner()).push(Arc::clone(&waker));
        Ok(Self { poll, events: mio::Events::with_capacity(64), waker })
    }

    /// Wakes `wait` with `token` whenever `source` (a DDS reader) has
    /// samples. mio's readiness is edge-triggered: take every sample on
    /// each wake.
    pub fn watch<S: mio::event::Source + ?Sized>(&self, source: &mut S, token: usize) -> io::Result<()> {
        self.poll.registry().register(source, Token(token), Interest::READABLE)
    }

    /// Wakes `wait` with `token` when `child` exits.
    pub fn watch_exit(&self, child: &Child, token: usize) -> io::Result<ChildExit> {
        let fd = pidfd(child)?;
        self.poll.registry().register(&mut SourceFd(&fd.as_raw_fd()), Token(token), Interest::READABLE)?;
        Ok(ChildExit { _fd: fd })
    }

    /// Wakes `wait` with `token` when `fd` (a pipe's read end) is readable
    /// or closed.
    pub fn watch_fd(&self, fd: RawFd, token: usize) -> io::Result<()> {
        self.poll.registry().register(&mut SourceFd(&fd), Token(token), Interest::READABLE)
    }

    /// Waits until something watched happens or `deadline` passes (never,
    /// without one), and returns the tokens of what happened: [`STOP`] for
    /// a stop request (also when one came before), nothing at the
    /// deadline.
    pub fn wait(&mut self, deadline: Option<Instant>) -> io::Result<Vec<usize>> {
        self.wait_inner(deadline, true)
    }

    /// [`Events::wait`] for a tool already stopping (draining what is
    /// still on its way): stop requests neither end it nor show in its
    /// answer.
    pub fn wait_while_stopping(&mut self, deadline: Instant) -> io::Result<Vec<usize>> {
        let mut tokens = self.wait_inner(Some(deadline), false)?;
        tokens.retain(|&t| t != STOP);
        Ok(tokens)
    }

    fn wait_inner(&mut self, deadline: Option<Instant>, stop_ends: bool) -> io::Result<Vec<usize>> {
        loop {
            if stop_ends && stop_requested() {
                return Ok(vec![STOP]);
            }
            let timeout = deadline.map(|d| d.saturating_duration_since(Instant::now()));
            match self.poll.poll(&mut self.events, timeout) {
                Ok(()) => {}
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            }
            let mut tokens: Vec<usize> = self.events.iter().map(|e| e.token().0).collect();
            if !stop_ends {
                tokens.retain(|&t| t != STOP);
            }
            if !tokens.is_empty() || deadline.is_some_and(|d| Instant::now() >= d) {
                return Ok(tokens);
            }
        }
    }

    /// Waits until `deadline`, or a stop request: whether the deadline
    /// came (false on a stop).
    pub fn until(&mut self, deadline: Instant) -> io::Result<bool> {
        loop {
            let tokens = self.wait(Some(deadline))?;
            if tokens.contains(&STOP) {
                return Ok(false);
            }
            if Instant::now() >= deadline {
                return Ok(true);
            }
        }
    }
}

impl Drop for Events {
    fn drop(&mut self) {
        wakers().lock().unwrap_or_else(|e| e.into_inner()).retain(|w| !Arc::ptr_eq(w, &self.waker));
    }
}

/// Waits for `child` to exit until `deadline`: its status, or `None` at
/// the deadline. A stop request does not cut this wait short: it is the
/// wait of a tool that is stopping its children.
pub fn exit_by(child: &mut Child, deadline: Instant) -> io::Result<Option<std::process::ExitStatus>> {
    if let Some(status) = child.try_wait()? {
        return Ok(Some(status));
    }
    let exit = pidfd(child)?;
    loop {
        if let Some(status) = child.try_wait()? {
            return Ok(Some(status));
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left == Duration::ZERO {
            return Ok(None);
        }
        let mut fds = [libc::pollfd { fd: exit.as_raw_fd(), events: libc::POLLIN, revents: 0 }];
        // Rounded up, so that the last wait does not end just short of it.
        let ms = i32::try_from(left.as_millis() + 1).unwrap_or(i32::MAX);
        // SAFETY: one valid pollfd.
        if unsafe { libc::poll(fds.as_mut_ptr(), 1, ms) } < 0 {
            let e = io::Error::last_os_error();
            if e.kind() != io::ErrorKind::Interrupted {
                return Err(e);
            }
        }
    }
}

/// `child`'s pidfd: readable once it has exited.
fn pidfd(child: &Child) -> io::Result<OwnedFd> {
    // SAFETY: pidfd_open takes a pid and flags and returns a new fd.
    let fd = unsafe { libc::syscall(libc::SYS_pidfd_open, child.id() as libc::pid_t, 0) };
    if fd < 0 {
        let e = io::Error::last_os_error();
        return Err(io::Error::new(
            e.kind(),
            format!("pidfd_open of process {} (Linux 5.3 or later): {e}", child.id()),
        ));
    }
    // SAFETY: the fd was just opened and is owned by nobody else.
    Ok(unsafe { OwnedFd::from_raw_fd(fd as RawFd) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::process::Command;

    #[test]
    fn a_childs_exit_wakes_the_wait() {
        let mut events = Events::new().unwrap();
        let mut child = Command::new("sh").args(["-c", "exit 3"]).spawn().unwrap();
        let _exit = events.watch_exit(&child, 7).unwrap();
        let started = Instant::now();
        let tokens = events.wait(Some(started + Duration::from_secs(30))).unwrap();
        assert_eq!(tokens, vec![7]);
        assert_eq!(child.wait().unwrap().code(), Some(3));
    }

    #[test]
    fn a_deadline_ends_the_wait_with_nothing() {
        let mut events = Events::new().unwrap();
        let mut child = Command::new("sleep").arg("30").spawn().unwrap();
        let _exit = events.watch_exit(&child, 1).unwrap();
        let deadline = Instant::now() + Duration::from_millis(50);
        assert_eq!(events.wait(Some(deadline)).unwrap(), Vec::<usize>::new());
        assert!(Instant::now() >= deadline);
        assert!(events.until(Instant::now() + Duration::from_millis(10)).unwrap());
        assert_eq!(exit_by(&mut child, Instant::now() + Duration::from_millis(20)).unwrap(), None);
        child.kill().unwrap();
        assert!(exit_by(&mut child, Instant::now() + Duration::from_secs(30)).unwrap().is_some());
    }
}
