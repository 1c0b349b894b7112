//! The CAN safety output through SocketCAN: the cyclic, doubled safety message of [`codec`] on a
//! raw CAN socket, with bus-off, controller errors and write errors reported as faults; and the
//! receiving side that `hrc-guard can-monitor` uses.

pub mod codec;

use std::io;
use std::time::{Duration, SystemTime};

use socketcan::{CanFrame, CanSocket, EmbeddedFrame, Frame, Socket, SocketOptions, StandardId};
use thiserror::Error;

pub use codec::{Reason, Receiver, SafetyMessage, StreamError, WireState};

/// A CAN output fault.
#[derive(Debug, Error)]
pub enum CanError {
    /// The interface could not be opened.
    #[error("CAN interface {iface}: {source}")]
    Open {
        /// Interface.
        iface: String,
        /// Cause.
        source: io::Error,
    },
    /// An identifier that is not a valid 11-bit id.
    #[error("CAN id 0x{0:X}: not an 11-bit identifier (or its +1 copy id is not)")]
    BadId(u32),
    /// The kernel refused a frame (interface down, queue full, no buffer).
    #[error("CAN interface {iface}: write failed: {source}")]
    Write {
        /// Interface.
        iface: String,
        /// Cause.
        source: io::Error,
    },
    /// The controller reported bus-off or another error frame.
    #[error("CAN interface {iface}: controller error: {what}")]
    Controller {
        /// Interface.
        iface: String,
        /// What the error frame said.
        what: String,
    },
}

/// The sending side: one raw socket, non-blocking, that also listens for error frames.
#[derive(Debug)]
pub struct CanOutput {
    iface: String,
    socket: CanSocket,
    base: StandardId,
    copy: StandardId,
    counter: u8,
}

fn std_id(id: u32) -> Result<StandardId, CanError> {
    u16::try_from(id).ok().and_then(StandardId::new).ok_or(CanError::BadId(id))
}

impl CanOutput {
    /// Opens `iface` to send on `base_id` and `base_id + 1`.
    pub fn open(iface: &str, base_id: u16) -> Result<CanOutput, CanError> {
        let base = std_id(u32::from(base_id))?;
        let copy = std_id(u32::from(base_id) + 1)?;
        let open_err = |source| CanError::Open { iface: iface.to_string(), source };
        let socket = CanSocket::open(iface).map_err(open_err)?;
        // Receive only error frames (bus-off, controller problems), never other nodes' traffic.
        socket.set_filter_drop_all().map_err(open_err)?;
        socket.set_error_filter_accept_all().map_err(open_err)?;
        socket.set_nonblocking(true).map_err(open_err)?;
        Ok(CanOutput { iface: iface.to_string(), socket, base, copy, counter: 0 })
    }

    /// Interface name.
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// Sends `msg` (its counter replaced by the next rolling value) as the normal frame and its
    /// inverted copy. Allocates nothing.
    pub fn send(&mut self, mut msg: SafetyMessage) -> Result<(), CanError> {
        self.check_errors()?;
        msg.counter = self.counter;
        self.counter = self.counter.wrapping_add(1);
        let normal = msg.encode(self.base.as_raw());
        let inverted = codec::invert(&normal);
        for (id, data) in [(self.base, &normal), (self.copy, &inverted)] {
            let frame = CanFrame::new(id, data).expect("8 bytes fit a classic frame");
            self.socket.write_frame(&frame).map_err(|source| CanError::Write { iface: self.iface.clone(), source })?;
        }
        Ok(())
    }

    /// Drains pending error frames; the first one is the fault.
    fn check_errors(&mut self) -> Result<(), CanError> {
        loop {
            match self.socket.read_frame() {
                Ok(CanFrame::Error(e)) => {
                    return Err(CanError::Controller { iface: self.iface.clone(), what: e.into_error().to_string() });
                }
                Ok(_) => continue,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(()),
                Err(source) => return Err(CanError::Write { iface: self.iface.clone(), source }),
            }
        }
    }
}

/// The receiving side: a socket filtered to the two identifiers, for can-monitor.
#[derive(Debug)]
pub struct CanListener {
    socket: CanSocket,
}

/// One received frame: identifier, data (up to 8), its length and arrival time, or an error
/// frame's text.
#[derive(Debug, Clone)]
pub enum Received {
    /// A data frame.
    Data {
        /// 11-bit id.
        id: u16,
        /// Data bytes.
        data: [u8; 8],
        /// Length.
        len: usize,
        /// When the kernel received it (`SO_TIMESTAMPNS`), on the monotonic clock, ns: a
        /// receiver's pair window and gaps judge the bus, not how late this process got to read.
        arrival_ns: u64,
    },
    /// A controller error frame.
    Error(String),
}

impl CanListener {
    /// Opens `iface`, receiving `base_id`, `base_id + 1` and error frames.
    pub fn open(iface: &str, base_id: u16) -> Result<CanListener, CanError> {
        let open_err = |source| CanError::Open { iface: iface.to_string(), source };
        let socket = CanSocket::open(iface).map_err(open_err)?;
        let mask = libc::CAN_SFF_MASK & !1;
        socket.set_filters(&[(u32::from(base_id) & mask, mask | libc::CAN_EFF_FLAG)]).map_err(open_err)?;
        socket.set_error_filter_accept_all().map_err(open_err)?;
        socket.set_recv_timestamp(true).map_err(open_err)?;
        Ok(CanListener { socket })
    }

    /// The next frame, or `Ok(None)` after `timeout` without one.
    pub fn recv(&self, timeout: Duration) -> io::Result<Option<Received>> {
        // SO_RCVTIMEO: zero would mean "block forever".
        self.socket.set_read_timeout(timeout.max(Duration::from_micros(1)))?;
        match self.socket.read_frame_with_timestamps() {
            Ok((CanFrame::Error(e), _)) => Ok(Some(Received::Error(e.into_error().to_string()))),
            Ok((f, ts)) => {
                let mut data = [0u8; 8];
                let len = f.data().len().min(8);
                data[..len].copy_from_slice(&f.data()[..len]);
                let arrival_ns = monotonic_from_wall(ts.socket);
                Ok(Some(Received::Data { id: (f.raw_id() & libc::CAN_SFF_MASK) as u16, data, len, arrival_ns }))
            }
            Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) => Ok(None),
            Err(e) => Err(e),
        }
    }
}

/// A kernel receive stamp (wall clock, as SO_TIMESTAMPNS gives it) moved onto the monotonic clock
/// by its age now; without a stamp, now.
fn monotonic_from_wall(stamp: Option<SystemTime>) -> u64 {
    let now_ns = crate::clock::kernel_monotonic_ns();
    let age_ns = stamp.and_then(|t| SystemTime::now().duration_since(t).ok()).map_or(0, |d| d.as_nanos() as u64);
    now_ns.saturating_sub(age_ns)
}
