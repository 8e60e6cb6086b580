//! Long work (training, evaluation) off the Python thread: it runs on a rayon pool of its
//! own with the GIL released, while the calling thread waits for it, calls the user's
//! `progress` callback with what it reports, and checks for signals. Python handles a
//! signal only on the main thread, between its own instructions, so a Ctrl-C reaches the
//! library only through this wait: the KeyboardInterrupt trips the call's own [`sef::Stop`],
//! as the CLI's signal handler trips the process's, and the work stops at its next safe
//! point (a training run writes its checkpoint first). Every call has its own handle, so a
//! stop stops that call only, whatever else trains in the process.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::mpsc::{self, RecvTimeoutError, Sender, SyncSender};
use std::time::Duration;

use pyo3::exceptions::PyKeyboardInterrupt;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{err, internal, invalid};

/// How often the waiting thread looks for a signal: a Ctrl-C is seen within this.
const POLL: Duration = Duration::from_millis(50);

/// One training iteration's figures, for the `progress` callback.
pub struct Figures {
    pub iteration: usize,
    pub iterations: usize,
    pub env_steps: u64,
    /// Per task.
    pub redundant_steps: Vec<f32>,
    pub success_rate: Vec<f32>,
    pub mean_return: Vec<f32>,
    pub policy_loss: Vec<f32>,
    pub value_loss: Vec<f32>,
}

impl Figures {
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("iteration", self.iteration)?;
        d.set_item("iterations", self.iterations)?;
        d.set_item("env_steps", self.env_steps)?;
        d.set_item("redundant_steps", &self.redundant_steps)?;
        d.set_item("success_rate", &self.success_rate)?;
        d.set_item("return", &self.mean_return)?;
        d.set_item("policy_loss", &self.policy_loss)?;
        d.set_item("value_loss", &self.value_loss)?;
        Ok(d)
    }
}

enum Message<T> {
    /// Figures for the callback, and where to say it has returned.
    Progress(Figures, SyncSender<()>),
    /// The work's result, or its panic.
    Done(std::thread::Result<sef::Result<T>>),
}

/// What the work reports its progress through, and the call's stop handle.
pub struct Reporter<T> {
    /// None without a callback.
    tx: Option<Sender<Message<T>>>,
    /// Tripped by this call's KeyboardInterrupt or its callback's exception.
    pub stop: sef::Stop,
}

impl<T> Reporter<T> {
    /// Hands `figures` to the callback and waits until it has returned, so that a stop it
    /// asks for (by raising) lands at this iteration.
    pub fn report(&self, figures: impl FnOnce() -> Figures) {
        if let Some(tx) = &self.tx {
            let (done, returned) = mpsc::sync_channel(1);
            if tx.send(Message::Progress(figures(), done)).is_ok() {
                // An error means the waiting thread is gone: nothing to wait for.
                let _ = returned.recv();
            }
        }
    }
}

/// The threads of a call's pool: `threads` (at least 1), at most the cores
/// ([`sef::cpu::threads`]), with a Python warning when it asked for more.
pub fn threads(py: Python<'_>, asked: Option<usize>) -> PyResult<usize> {
    if asked == Some(0) {
        return Err(invalid("threads", "expected a whole number of at least 1, got 0"));
    }
    let (n, cores) = sef::cpu::threads(asked);
    if let Some(asked) = asked.filter(|&a| a > cores) {
        let message = format!("threads={asked} is more than the {cores} cores this process can use; using {cores}");
        py.import("warnings")?.call_method1("warn", (message,))?;
    }
    Ok(n)
}

/// Asks the work to stop at its next safe point, because of `e` (the first such is kept).
fn stop(handle: &sef::Stop, e: PyErr, raised: &mut Option<PyErr>) {
    handle.trip();
    raised.get_or_insert(e);
}

/// Runs `work` on a pool of `threads` threads with the GIL released and waits for it (see
/// the module's comment). A KeyboardInterrupt, or an exception from `progress`, stops the
/// work at its next safe point and is raised once it has stopped; a stop by Ctrl-C raises
/// KeyboardInterrupt with the CLI's message (`interrupted: checkpoint written ...`). A
/// second Ctrl-C does not abandon the work's last save: the wait goes on to the safe point.
pub fn run<T: Send>(
    py: Python<'_>,
    threads: usize,
    progress: Option<&Bound<'_, PyAny>>,
    work: impl FnOnce(&Reporter<T>) -> sef::Result<T> + Send,
) -> PyResult<T> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| invalid("threads", e.to_string()))?;
    let (tx, rx) = mpsc::channel();
    let handle = sef::Stop::new();
    let reporter = Reporter {
        tx: progress.is_some().then(|| tx.clone()),
        stop: handle.clone(),
    };
    // The first exception raised while waiting: it stopped the work.
    let mut raised: Option<PyErr> = None;
    let done = std::thread::scope(|scope| {
        scope.spawn(move || {
            let result = catch_unwind(AssertUnwindSafe(|| pool.install(|| work(&reporter))));
            // Nothing to do if the waiting thread is gone.
            let _ = tx.send(Message::Done(result));
        });
        let mut rx = rx;
        loop {
            let (message, back) = py.detach(move || (rx.recv_timeout(POLL), rx));
            rx = back;
            match message {
                Ok(Message::Done(result)) => break result,
                Ok(Message::Progress(figures, returned)) => {
                    if let (Some(callback), None) = (progress, &raised)
                        && let Err(e) = figures.to_dict(py).and_then(|d| callback.call1((d,)))
                    {
                        stop(&handle, e, &mut raised);
                    }
                    // The worker waits on this; it cannot be gone before it sends Done.
                    let _ = returned.send(());
                }
                Err(RecvTimeoutError::Timeout) => {
                    if let Err(e) = py.check_signals() {
                        stop(&handle, e, &mut raised);
                    }
                }
                // The worker always sends Done before it ends.
                Err(RecvTimeoutError::Disconnected) => unreachable!("the worker ended without a result"),
            }
        }
    });
    let result = done.map_err(internal)?;
    match (result, raised) {
        (Ok(value), None) => Ok(value),
        // A Ctrl-C: the library's message says where the work stopped and what it kept.
        (Err(e @ sef::Error::Interrupted(_)), Some(raised)) if raised.is_instance_of::<PyKeyboardInterrupt>(py) => {
            Err(err(e))
        }
        // The callback's own exception stopped the work: raise it.
        (Err(sef::Error::Interrupted(_)) | Ok(_), Some(raised)) => Err(raised),
        (Err(e), _) => Err(err(e)),
    }
}
