//! Signals become a shutdown event (mini-redis style "shutdown is passed in"): the first
//! SIGINT or SIGTERM triggers [`Shutdown`]; a second one exits the process at once with
//! [`Exit::Interrupted`](crate::Exit::Interrupted).

use tokio::signal::unix::{signal, SignalKind};
use tokio::sync::watch;

use crate::{Exit, TransportError};

/// A cloneable shutdown event.
#[derive(Debug, Clone)]
pub struct Shutdown {
    rx: watch::Receiver<bool>,
}

/// Triggers a [`Shutdown`] by hand (tests, bounded runs).
#[derive(Debug, Clone)]
pub struct Trigger {
    tx: std::sync::Arc<watch::Sender<bool>>,
}

impl Trigger {
    /// Fires the event (idempotent).
    pub fn fire(&self) {
        self.tx.send_replace(true);
    }
}

impl Shutdown {
    /// A shutdown event with no signal handling, and its trigger.
    pub fn manual() -> (Trigger, Shutdown) {
        let (tx, rx) = watch::channel(false);
        (
            Trigger {
                tx: std::sync::Arc::new(tx),
            },
            Shutdown { rx },
        )
    }

    /// Whether the event has fired.
    pub fn is_triggered(&self) -> bool {
        *self.rx.borrow()
    }

    /// Resolves once the event fires (at once if it already has). Cancel-safe.
    pub async fn recv(&mut self) {
        // An error means every trigger is gone: nothing can fire any more, wait forever.
        if self.rx.wait_for(|v| *v).await.is_err() {
            std::future::pending::<()>().await;
        }
    }
}

/// Installs SIGINT and SIGTERM handlers (must be called inside a tokio runtime): the first
/// signal fires the returned event, the second exits the process immediately with code 130.
pub fn install() -> Result<Shutdown, TransportError> {
    let mut int = signal(SignalKind::interrupt()).map_err(|source| TransportError::Signal {
        signal: "SIGINT",
        source,
    })?;
    let mut term = signal(SignalKind::terminate()).map_err(|source| TransportError::Signal {
        signal: "SIGTERM",
        source,
    })?;
    let (trigger, shutdown) = Shutdown::manual();
    tokio::spawn(async move {
        let mut count = 0u32;
        loop {
            let name = tokio::select! {
                _ = int.recv() => "SIGINT",
                _ = term.recv() => "SIGTERM",
            };
            count += 1;
            if count == 1 {
                tracing::info!(
                    signal = name,
                    "shutting down (send it again to exit at once)"
                );
                trigger.fire();
            } else {
                tracing::warn!(signal = name, "second signal: exiting at once");
                std::process::exit(Exit::Interrupted.code());
            }
        }
    });
    Ok(shutdown)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn manual_trigger_wakes_every_clone() {
        let (t, s) = Shutdown::manual();
        let mut a = s.clone();
        let mut b = s;
        assert!(!a.is_triggered());
        let h = tokio::spawn(async move { b.recv().await });
        t.fire();
        a.recv().await;
        tokio::time::timeout(std::time::Duration::from_secs(5), h)
            .await
            .expect("woken")
            .expect("joined");
        assert!(a.is_triggered());
    }
}
