//! A CAN controller going bus-off or error-passive under the CANopen master: the SocketCAN
//! transport (on a fake socket: this kernel has no CAN interfaces) turns the error frame into the
//! end of the link, and the master reports it as `LinkDown` naming the condition — the event a
//! session turns into a fault. Reports that do not end the link leave it up.

use std::io;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use leg_drivers::can::CanFrame;
use leg_drivers::can::socketcan::{RawCanSocket, SocketCanTransport, to_socketcan};
use leg_drivers::canopen::master::{Master, MasterEvent};

/// Delivers its script in order, then waits for ever (a quiet bus).
struct ScriptedSocket {
    script: Mutex<Vec<socketcan::CanFrame>>,
}

impl RawCanSocket for ScriptedSocket {
    fn write(
        &self,
        _frame: socketcan::CanFrame,
    ) -> leg_drivers::can::BoxFuture<'_, io::Result<()>> {
        Box::pin(async { Ok(()) })
    }
    fn read(&self) -> leg_drivers::can::BoxFuture<'_, io::Result<socketcan::CanFrame>> {
        let next = {
            let mut s = self.script.lock().unwrap();
            if s.is_empty() {
                None
            } else {
                Some(s.remove(0))
            }
        };
        Box::pin(async move {
            match next {
                Some(f) => Ok(f),
                None => std::future::pending().await,
            }
        })
    }
    fn set_error_filter(&self, _mask: u32) -> io::Result<()> {
        Ok(())
    }
}

fn error_frame(class: u32, data1: u8) -> socketcan::CanFrame {
    socketcan::CanFrame::Error(
        socketcan::CanErrorFrame::new_error(class, &[0, data1, 0, 0, 0, 0, 0, 0]).unwrap(),
    )
}

/// The first `LinkDown` within a second, if any.
async fn link_down_after(script: Vec<socketcan::CanFrame>) -> Option<String> {
    let sock = ScriptedSocket {
        script: Mutex::new(script),
    };
    let t = SocketCanTransport::with_socket("socketcan:fake0".into(), sock).unwrap();
    let master = Master::new(Arc::new(t), Duration::from_millis(100));
    let mut events = master.subscribe();
    let wait = async {
        loop {
            match events.recv().await {
                Ok(MasterEvent::LinkDown(why)) => return why,
                Ok(_) => {}
                Err(e) => panic!("events: {e}"),
            }
        }
    };
    tokio::time::timeout(Duration::from_secs(1), wait)
        .await
        .ok()
}

#[tokio::test]
async fn bus_off_and_error_passive_take_the_link_down_naming_the_condition() {
    let heartbeat = to_socketcan(&CanFrame::new(0x701, &[5]).unwrap()).unwrap();
    let why = link_down_after(vec![heartbeat, error_frame(libc::CAN_ERR_BUSOFF, 0)])
        .await
        .expect("no LinkDown after bus-off");
    assert!(
        why.contains("socketcan:fake0") && why.contains("bus-off"),
        "{why}"
    );
    let why = link_down_after(vec![error_frame(
        libc::CAN_ERR_CRTL,
        libc::CAN_ERR_CRTL_RX_PASSIVE as u8,
    )])
    .await
    .expect("no LinkDown after error-passive");
    assert!(why.contains("error-passive"), "{why}");
}

#[tokio::test]
async fn warnings_and_protocol_errors_leave_the_link_up() {
    let warning = (libc::CAN_ERR_CRTL_RX_WARNING | libc::CAN_ERR_CRTL_TX_WARNING) as u8;
    let script = vec![
        error_frame(libc::CAN_ERR_CRTL, warning),
        error_frame(libc::CAN_ERR_ACK, 0),
        error_frame(libc::CAN_ERR_RESTARTED, 0),
    ];
    assert_eq!(link_down_after(script).await, None);
}
