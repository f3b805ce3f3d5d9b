//! A live-state publisher killed with SIGKILL leaves stale iceoryx2 resources; the next start cleans
//! them, succeeds (the service admits one publisher only) and existing subscribers reconnect.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use leg_daemon::live::{LiveConfig, LiveSubscriber, monotonic_ns};

/// Start `leg live-demo` and wait until it has published its first sample.
fn start_demo(prefix: &str) -> Child {
    let mut child = Command::new(env!("CARGO_BIN_EXE_leg"))
        .args(["live-demo", "--service-prefix", prefix, "--rate", "200"])
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn leg live-demo");
    let stdout = child.stdout.take().expect("stdout");
    let mut line = String::new();
    BufReader::new(stdout)
        .read_line(&mut line)
        .expect("read the ready line");
    assert!(
        line.starts_with("publishing"),
        "live-demo did not start: {line:?} (status {:?})",
        child.try_wait()
    );
    child
}

/// States of the nodes that belong to process `pid`: (alive, dead).
fn nodes_of(pid: u32) -> (usize, usize) {
    let (mut alive, mut dead) = (0, 0);
    Node::<ipc::Service>::list(Config::global_config(), |state| {
        match &state {
            NodeState::Alive(v)
                if v.details()
                    .as_ref()
                    .is_some_and(|d| d.process_id().value() as u32 == pid) =>
            {
                alive += 1
            }
            NodeState::Dead(v)
                if v.details()
                    .as_ref()
                    .is_some_and(|d| d.process_id().value() as u32 == pid) =>
            {
                dead += 1
            }
            _ => {}
        }
        CallbackProgression::Continue
    })
    .expect("list nodes");
    (alive, dead)
}

fn wait_sample_after(
    sub: &LiveSubscriber,
    t_ns: u64,
    timeout: Duration,
) -> Option<leg_daemon::live::LiveState> {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if let Some(s) = sub.latest().expect("receive")
            && s.publish_time_ns > t_ns
        {
            return Some(s);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    None
}

#[test]
fn restart_after_sigkill_succeeds_and_subscribers_reconnect() {
    let prefix = format!("leg-test-{}-restart", std::process::id());
    let cfg = LiveConfig::with_prefix(prefix.clone());

    let mut first = start_demo(&prefix);
    let first_pid = first.id();
    let sub = LiveSubscriber::new(&cfg).expect("subscribe");
    let s = wait_sample_after(&sub, 0, Duration::from_secs(10))
        .expect("samples from the first publisher");
    assert_eq!(sub.publisher_count(), 1);
    assert!(s.is_compatible());
    let (alive, _) = nodes_of(first_pid);
    assert!(alive >= 1, "the first publisher's node is alive");

    first.kill().expect("SIGKILL"); // Child::kill sends SIGKILL on Unix
    let status = first.wait().expect("reap");
    assert!(!status.success());
    let killed_at = monotonic_ns();
    // The killed process could not unregister: its node is left behind, now dead (unless another
    // process on this machine already cleaned it up, which is fine too).
    let (alive, dead) = nodes_of(first_pid);
    assert_eq!(alive, 0);
    eprintln!("dead nodes left by the killed publisher: {dead}");

    let mut second = start_demo(&prefix);
    // The stale node is gone and its publisher slot freed: exactly one (the new) publisher.
    assert_eq!(
        nodes_of(first_pid),
        (0, 0),
        "stale resources of pid {first_pid} were not cleaned"
    );
    // The subscriber created before the crash receives from the new publisher without re-subscribing.
    let s = wait_sample_after(&sub, killed_at, Duration::from_secs(10))
        .expect("samples from the restarted publisher");
    assert!(
        s.cycle < 10_000,
        "a fresh publisher restarts its cycle count, got {}",
        s.cycle
    );
    assert_eq!(sub.publisher_count(), 1);
    // A new subscriber connects as well.
    let late = LiveSubscriber::new(&cfg).expect("subscribe after restart");
    assert!(wait_sample_after(&late, killed_at, Duration::from_secs(10)).is_some());

    second.kill().expect("kill");
    let _ = second.wait();
}
