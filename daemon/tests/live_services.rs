//! In-process tests of the live-state services: history for late joiners, no backpressure from slow
//! subscribers, 8 concurrent subscribers, events with history and notifications, one publisher per prefix.

use std::time::Duration;

use leg_daemon::live::demo::demo_state;
use leg_daemon::live::{
    EventKind, EventPublisher, EventSubscriber, LiveConfig, LiveError, LiveEvent, LivePublisher,
    LiveSubscriber, fault,
};

fn config(test: &str) -> LiveConfig {
    LiveConfig::with_prefix(format!("leg-test-{}-{test}", std::process::id()))
}

#[test]
fn late_joiner_gets_the_latest_sample_from_history() {
    let cfg = config("history");
    let mut publisher = LivePublisher::new(&cfg).unwrap();
    for c in 0..5 {
        publisher.publish(&demo_state(c, 1000 + c)).unwrap();
    }
    let sub = LiveSubscriber::new(&cfg).unwrap();
    // The daemon publishes every cycle; here the publisher is idle, so let it attach the late joiner.
    publisher.update_connections().unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    let s = loop {
        if let Some(s) = sub.receive().unwrap() {
            break s;
        }
        assert!(std::time::Instant::now() < deadline, "no history sample");
        std::thread::sleep(Duration::from_millis(1));
    };
    // The first sample a late joiner sees is the newest one, and only that one (history 1).
    assert_eq!(s.cycle, 4);
    assert_eq!(s.time_ns, 1004);
    assert!(s.is_compatible());
    assert!(s.publish_time_ns > 0, "publish stamps the send time");
    assert_eq!(sub.receive().unwrap(), None);
}

#[test]
fn a_subscriber_that_never_reads_does_not_block_the_publisher() {
    let cfg = config("slow");
    let mut publisher = LivePublisher::new(&cfg).unwrap();
    let sub = LiveSubscriber::new(&cfg).unwrap();
    let n = 5000;
    for c in 0..n {
        let reached = publisher.publish(&demo_state(c, c)).unwrap();
        assert_eq!(
            reached, 1,
            "cycle {c} not delivered to the attached subscriber"
        );
    }
    assert_eq!(publisher.published(), n);
    assert_eq!(publisher.failures(), 0);
    // The subscriber lost the oldest samples (safe overflow) and holds only the newest ones.
    let mut got = Vec::new();
    while let Some(s) = sub.receive().unwrap() {
        got.push(s.cycle);
    }
    assert!(
        !got.is_empty() && got.len() <= cfg.subscriber_buffer,
        "{got:?}"
    );
    assert_eq!(got.last(), Some(&(n - 1)));
    assert!(got.windows(2).all(|w| w[1] == w[0] + 1), "{got:?}");
}

#[test]
fn eight_subscribers_each_receive_every_sample() {
    let cfg = config("eight");
    let mut publisher = LivePublisher::new(&cfg).unwrap();
    let subs: Vec<_> = (0..8).map(|_| LiveSubscriber::new(&cfg).unwrap()).collect();
    assert_eq!(publisher.subscriber_count(), 8);
    for c in 0..3 {
        assert_eq!(publisher.publish(&demo_state(c, c)).unwrap(), 8);
    }
    for (i, sub) in subs.iter().enumerate() {
        let cycles: Vec<u64> = std::iter::from_fn(|| sub.receive().unwrap())
            .map(|s| s.cycle)
            .collect();
        assert_eq!(cycles, vec![0, 1, 2], "subscriber {i}");
        assert_eq!(sub.publisher_count(), 1);
    }
}

#[test]
fn subscribing_without_a_daemon_says_so() {
    let cfg = config("absent");
    match LiveSubscriber::new(&cfg) {
        Err(e @ LiveError::NotPublished { .. }) => {
            assert!(e.to_string().contains("no daemon is publishing"), "{e}");
            assert!(e.to_string().contains(&cfg.state_service()), "{e}");
        }
        other => panic!("expected NotPublished, got {other:?}"),
    }
}

#[test]
fn a_second_publisher_on_the_same_prefix_is_refused() {
    let cfg = config("single");
    let _first = LivePublisher::new(&cfg).unwrap();
    assert!(matches!(
        LivePublisher::new(&cfg),
        Err(LiveError::Port {
            port: "publisher",
            ..
        })
    ));
}

#[test]
fn events_reach_late_joiners_in_order_and_wake_listeners() {
    let cfg = config("events");
    let events = EventPublisher::new(&cfg).unwrap();
    events
        .emit(LiveEvent::new(
            EventKind::ExperimentStarted,
            1,
            0,
            0,
            0,
            "multisine-a",
        ))
        .unwrap();
    events
        .emit(LiveEvent::new(
            EventKind::PhaseChanged,
            2,
            10,
            3,
            0,
            "identification",
        ))
        .unwrap();
    events
        .emit(LiveEvent::new(
            EventKind::Fault,
            3,
            11,
            7,
            fault::DRIVE_EMCY,
            "EMCY 0x2310",
        ))
        .unwrap();
    let sub = EventSubscriber::new(&cfg).unwrap();
    // The daemon's housekeeping does this periodically; it hands the history to the late joiner.
    events.update_connections().unwrap();
    let got: Vec<LiveEvent> = std::iter::from_fn(|| sub.try_next().unwrap()).collect();
    assert_eq!(got.iter().map(|e| e.seq).collect::<Vec<_>>(), vec![0, 1, 2]);
    assert_eq!(got[0].event_kind(), Some(EventKind::ExperimentStarted));
    assert_eq!(got[0].text(), "multisine-a");
    assert_eq!(got[2].event_kind(), Some(EventKind::Fault));
    assert_eq!(got[2].fault_flags, fault::DRIVE_EMCY);
    assert_eq!(got[2].text(), "EMCY 0x2310");

    // A later event emitted from another thread wakes the waiting subscriber.
    let events = std::sync::Arc::new(events);
    let e2 = events.clone();
    let t = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(50));
        e2.emit(LiveEvent::new(
            EventKind::ExperimentFinished,
            4,
            99,
            6,
            0,
            "done",
        ))
        .unwrap()
    });
    let next = sub
        .next_timeout(Duration::from_secs(10))
        .unwrap()
        .expect("finished event");
    assert_eq!(next.event_kind(), Some(EventKind::ExperimentFinished));
    assert_eq!(next.seq, t.join().unwrap());
}
