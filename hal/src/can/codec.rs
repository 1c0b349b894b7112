//! The CAN safety message: its byte layout, CRC and rolling counter, and the receiver's checks. Pure
//! (no sockets), so every rule a receiver applies is unit-tested here; `hal/can/hrc-guard.dbc`
//! describes the same layout for bus tools.
//!
//! Layout (classic CAN, 8 bytes, little-endian), sent on `base_id` and, bit-inverted byte by
//! byte, on `base_id + 1` right after it, as CANopen Safety (EN 50325-5) SRDOs do:
//!
//! | byte | field |
//! |---|---|
//! | 0 | state: 0 RUN, 1 WARN, 2 STOP |
//! | 1 | reason code ([`Reason`]) |
//! | 2-3 | minimum separation, mm (u16; 0xFFFF = nobody seen) |
//! | 4 | activity id (0-9; 0xFF unknown) |
//! | 5 | rolling counter, +1 (mod 256) every message |
//! | 6 | flags: bit 0 = a fault is active, bit 1 = the restart interlock waits for a reset |
//! | 7 | CRC-8/AUTOSAR (poly 0x2F, init 0xFF, xor-out 0xFF) over the frame's 11-bit id (2 bytes, LE) and bytes 0-6 |
//!
//! Receiver rule (documented timeout): a receiver must go to STOP unless it has, within
//! [`RECEIVER_TIMEOUT_MS`] of the last accepted pair, accepted another pair: a normal frame and its
//! inverted copy within [`PAIR_WINDOW_MS`] of each other, both with a valid CRC, the copy the exact
//! bit-inverse, and the counter one more than the last accepted one (a repeated counter is a stale
//! frame, a skip of more than [`MAX_COUNTER_STEP`] means frames were lost).

use thiserror::Error;

/// Default identifier of the normal frame; the inverted copy is on `+ 1`.
pub const DEFAULT_BASE_ID: u16 = 0x1A0;
/// Default period of the cyclic message, ms.
pub const DEFAULT_CYCLE_MS: u32 = 20;
/// After this long without an accepted pair a receiver must STOP, ms (5 default cycles).
pub const RECEIVER_TIMEOUT_MS: u32 = 100;
/// The inverted copy must follow its normal frame within this, ms.
pub const PAIR_WINDOW_MS: u32 = 10;
/// The largest counter step a receiver accepts (on-change messages between cycles advance it too).
pub const MAX_COUNTER_STEP: u8 = 4;
/// Separation value meaning "nobody seen".
pub const SEPARATION_NONE_MM: u16 = 0xFFFF;

/// The output state as it travels on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WireState {
    /// May run.
    Run = 0,
    /// Slow down.
    Warn = 1,
    /// Protective stop.
    Stop = 2,
}

/// Why the state is what it is (byte 1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Reason {
    /// Nothing: RUN.
    None = 0,
    /// Power-up, waiting for the interlock.
    PowerUp = 1,
    /// A person within the protective separation distance.
    Separation = 2,
    /// A person inside a zone.
    Zone = 3,
    /// An activity rule.
    Rule = 4,
    /// A camera fault (stale, frozen, unplugged, too few).
    CameraFault = 5,
    /// A pipeline stage missed its deadline or died.
    StageFault = 6,
    /// An output (GPIO, CAN) fault.
    OutputFault = 7,
    /// Any other fault (clock, model, calibration, input).
    OtherFault = 8,
    /// The daemon is shutting down.
    Shutdown = 9,
}

impl Reason {
    /// The reason with code `c`.
    pub fn from_code(c: u8) -> Option<Reason> {
        use Reason::*;
        [None, PowerUp, Separation, Zone, Rule, CameraFault, StageFault, OutputFault, OtherFault, Shutdown]
            .into_iter()
            .find(|r| *r as u8 == c)
    }

    /// snake_case name.
    pub const fn name(self) -> &'static str {
        match self {
            Reason::None => "none",
            Reason::PowerUp => "power_up",
            Reason::Separation => "separation",
            Reason::Zone => "zone",
            Reason::Rule => "rule",
            Reason::CameraFault => "camera_fault",
            Reason::StageFault => "stage_fault",
            Reason::OutputFault => "output_fault",
            Reason::OtherFault => "other_fault",
            Reason::Shutdown => "shutdown",
        }
    }
}

/// One safety message's content.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SafetyMessage {
    /// State.
    pub state: WireState,
    /// Reason.
    pub reason: Reason,
    /// Minimum separation, mm ([`SEPARATION_NONE_MM`]: nobody).
    pub min_separation_mm: u16,
    /// Activity id, 0xFF unknown.
    pub activity: u8,
    /// Rolling counter.
    pub counter: u8,
    /// A fault is active.
    pub fault: bool,
    /// The interlock waits for a manual reset.
    pub reset_required: bool,
}

/// Why a frame or a pair was refused.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum CodecError {
    /// Not 8 data bytes.
    #[error("frame 0x{id:03X}: {len} data bytes, the safety message has 8")]
    Length {
        /// Identifier.
        id: u16,
        /// Its length.
        len: usize,
    },
    /// CRC mismatch.
    #[error("frame 0x{id:03X}: CRC 0x{got:02X}, expected 0x{expected:02X}")]
    Crc {
        /// Identifier.
        id: u16,
        /// In the frame.
        got: u8,
        /// Computed.
        expected: u8,
    },
    /// Unknown state byte.
    #[error("frame 0x{id:03X}: state byte {value} is not 0 (RUN), 1 (WARN) or 2 (STOP)")]
    State {
        /// Identifier.
        id: u16,
        /// Value.
        value: u8,
    },
    /// Unknown reason code.
    #[error("frame 0x{id:03X}: reason code {value} is unknown")]
    Reason {
        /// Identifier.
        id: u16,
        /// Value.
        value: u8,
    },
    /// Reserved flag bits set.
    #[error("frame 0x{id:03X}: reserved flag bits set (flags 0x{value:02X})")]
    Flags {
        /// Identifier.
        id: u16,
        /// Value.
        value: u8,
    },
    /// The inverted copy is not the bit-inverse of the normal frame.
    #[error("inverted copy 0x{id:03X} is not the bit-inverse of its normal frame (byte {byte})")]
    NotInverse {
        /// Identifier of the copy.
        id: u16,
        /// First differing byte.
        byte: usize,
    },
}

/// CRC-8/AUTOSAR (poly 0x2F, init 0xFF, xor-out 0xFF; check value of "123456789" is 0xDF).
pub fn crc8_autosar(bytes: impl IntoIterator<Item = u8>) -> u8 {
    let mut crc = 0xFFu8;
    for b in bytes {
        crc ^= b;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 { (crc << 1) ^ 0x2F } else { crc << 1 };
        }
    }
    crc ^ 0xFF
}

fn frame_crc(id: u16, payload: &[u8]) -> u8 {
    crc8_autosar(id.to_le_bytes().into_iter().chain(payload[..7].iter().copied()))
}

impl SafetyMessage {
    /// The 8 data bytes of the normal frame sent on `id`.
    pub fn encode(&self, id: u16) -> [u8; 8] {
        let sep = self.min_separation_mm.to_le_bytes();
        let flags = u8::from(self.fault) | (u8::from(self.reset_required) << 1);
        let mut b = [self.state as u8, self.reason as u8, sep[0], sep[1], self.activity, self.counter, flags, 0];
        b[7] = frame_crc(id, &b);
        b
    }

    /// The decoded normal frame received on `id`.
    pub fn decode(id: u16, data: &[u8]) -> Result<SafetyMessage, CodecError> {
        if data.len() != 8 {
            return Err(CodecError::Length { id, len: data.len() });
        }
        let expected = frame_crc(id, data);
        if data[7] != expected {
            return Err(CodecError::Crc { id, got: data[7], expected });
        }
        let state = match data[0] {
            0 => WireState::Run,
            1 => WireState::Warn,
            2 => WireState::Stop,
            value => return Err(CodecError::State { id, value }),
        };
        let reason = Reason::from_code(data[1]).ok_or(CodecError::Reason { id, value: data[1] })?;
        if data[6] & !0b11 != 0 {
            return Err(CodecError::Flags { id, value: data[6] });
        }
        Ok(SafetyMessage {
            state,
            reason,
            min_separation_mm: u16::from_le_bytes([data[2], data[3]]),
            activity: data[4],
            counter: data[5],
            fault: data[6] & 1 != 0,
            reset_required: data[6] & 2 != 0,
        })
    }
}

/// The inverted copy's bytes: every bit of the normal frame's bytes flipped.
pub fn invert(normal: &[u8; 8]) -> [u8; 8] {
    normal.map(|b| !b)
}

/// Checks that `copy` (received on `copy_id`) is the exact bit-inverse of `normal`.
pub fn check_inverse(normal: &[u8], copy_id: u16, copy: &[u8]) -> Result<(), CodecError> {
    if copy.len() != 8 {
        return Err(CodecError::Length { id: copy_id, len: copy.len() });
    }
    match normal.iter().zip(copy).position(|(a, b)| *a != !*b) {
        Some(byte) => Err(CodecError::NotInverse { id: copy_id, byte }),
        None => Ok(()),
    }
}

/// A receiver-side verdict on the stream (what can-monitor reports, what a robot controller does).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum StreamError {
    /// A frame was refused.
    #[error(transparent)]
    Frame(#[from] CodecError),
    /// A normal frame without its inverted copy in time (or a copy without its normal frame).
    #[error("frame pair incomplete: {0}")]
    Unpaired(&'static str),
    /// The counter repeated (stale or replayed frame).
    #[error("rolling counter repeated ({counter})")]
    CounterRepeated {
        /// Value.
        counter: u8,
    },
    /// The counter jumped by more than [`MAX_COUNTER_STEP`].
    #[error("rolling counter jumped from {from} to {to}: frames lost")]
    CounterJump {
        /// Last accepted.
        from: u8,
        /// Received.
        to: u8,
    },
    /// No accepted pair for longer than the receiver timeout.
    #[error("no valid message pair for {silent_ms} ms (timeout {timeout_ms} ms): receiver must STOP")]
    Timeout {
        /// Silence, ms.
        silent_ms: u64,
        /// Timeout, ms.
        timeout_ms: u64,
    },
}

/// The receiver's state machine: feed it every frame on the two identifiers and ask it whether it
/// timed out; it accepts a message only as a complete, consistent pair.
#[derive(Debug, Clone)]
pub struct Receiver {
    base_id: u16,
    timeout_ns: u64,
    pair_window_ns: u64,
    pending: Option<([u8; 8], u64)>,
    last_counter: Option<u8>,
    last_accepted_ns: Option<u64>,
}

impl Receiver {
    /// A receiver for `base_id` (and `base_id + 1`) with the given timeout.
    pub fn new(base_id: u16, timeout_ms: u32) -> Receiver {
        Receiver {
            base_id,
            timeout_ns: u64::from(timeout_ms) * 1_000_000,
            pair_window_ns: u64::from(PAIR_WINDOW_MS) * 1_000_000,
            pending: None,
            last_counter: None,
            last_accepted_ns: None,
        }
    }

    /// Feeds one received frame at monotonic time `now_ns`. `Ok(Some(msg))` when it completed an
    /// accepted pair, `Ok(None)` for a normal frame awaiting its copy or a foreign id.
    pub fn feed(&mut self, id: u16, data: &[u8], now_ns: u64) -> Result<Option<SafetyMessage>, StreamError> {
        if id == self.base_id {
            SafetyMessage::decode(id, data)?;
            let stale = self.pending.replace((data.try_into().expect("length checked by decode"), now_ns));
            if stale.is_some() {
                return Err(StreamError::Unpaired("normal frame without its inverted copy"));
            }
            return Ok(None);
        }
        if id != self.base_id.wrapping_add(1) {
            return Ok(None);
        }
        let Some((normal, t_ns)) = self.pending.take() else {
            if self.last_accepted_ns.is_none() {
                // Listening started between a normal frame and its copy: nothing to refuse yet.
                return Ok(None);
            }
            return Err(StreamError::Unpaired("inverted copy without its normal frame"));
        };
        if now_ns.saturating_sub(t_ns) > self.pair_window_ns {
            return Err(StreamError::Unpaired("inverted copy arrived after the pair window"));
        }
        check_inverse(&normal, id, data)?;
        let msg = SafetyMessage::decode(self.base_id, &normal)?;
        if let Some(last) = self.last_counter {
            let step = msg.counter.wrapping_sub(last);
            if step == 0 {
                return Err(StreamError::CounterRepeated { counter: msg.counter });
            }
            if step > MAX_COUNTER_STEP {
                self.last_counter = Some(msg.counter);
                return Err(StreamError::CounterJump { from: last, to: msg.counter });
            }
        }
        self.last_counter = Some(msg.counter);
        self.last_accepted_ns = Some(now_ns);
        Ok(Some(msg))
    }

    /// `Err(Timeout)` when nothing was accepted within the timeout (counting from `start_ns` when
    /// nothing was ever accepted).
    pub fn check_timeout(&self, start_ns: u64, now_ns: u64) -> Result<(), StreamError> {
        let since = self.last_accepted_ns.unwrap_or(start_ns);
        let silent = now_ns.saturating_sub(since);
        if silent > self.timeout_ns {
            return Err(StreamError::Timeout {
                silent_ms: silent / 1_000_000,
                timeout_ms: self.timeout_ns / 1_000_000,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(counter: u8) -> SafetyMessage {
        SafetyMessage {
            state: WireState::Warn,
            reason: Reason::Separation,
            min_separation_mm: 1234,
            activity: 3,
            counter,
            fault: false,
            reset_required: true,
        }
    }

    #[test]
    fn crc8_autosar_check_value() {
        assert_eq!(crc8_autosar(*b"123456789"), 0xDF);
    }

    #[test]
    fn round_trip_and_layout() {
        let b = msg(7).encode(DEFAULT_BASE_ID);
        assert_eq!(&b[..7], &[1, 2, 0xD2, 0x04, 3, 7, 0b10]);
        assert_eq!(SafetyMessage::decode(DEFAULT_BASE_ID, &b), Ok(msg(7)));
    }

    #[test]
    fn crc_covers_the_identifier() {
        let b = msg(7).encode(DEFAULT_BASE_ID);
        assert!(matches!(SafetyMessage::decode(0x2A0, &b), Err(CodecError::Crc { id: 0x2A0, .. })));
    }

    #[test]
    fn bad_frames_get_clear_errors() {
        let good = msg(1).encode(DEFAULT_BASE_ID);
        let err = SafetyMessage::decode(DEFAULT_BASE_ID, &good[..6]).unwrap_err();
        assert_eq!(err.to_string(), "frame 0x1A0: 6 data bytes, the safety message has 8");
        for byte in 0..8 {
            let mut b = good;
            b[byte] ^= 0x10;
            assert!(matches!(SafetyMessage::decode(DEFAULT_BASE_ID, &b), Err(CodecError::Crc { .. })), "byte {byte}");
        }
        let mut b = good;
        b[0] = 5;
        b[7] = frame_crc(DEFAULT_BASE_ID, &b);
        assert_eq!(SafetyMessage::decode(DEFAULT_BASE_ID, &b), Err(CodecError::State { id: 0x1A0, value: 5 }));
        let mut b = good;
        b[1] = 200;
        b[7] = frame_crc(DEFAULT_BASE_ID, &b);
        assert!(SafetyMessage::decode(DEFAULT_BASE_ID, &b).unwrap_err().to_string().contains("reason code 200"));
        let mut b = good;
        b[6] = 0x80;
        b[7] = frame_crc(DEFAULT_BASE_ID, &b);
        assert!(matches!(SafetyMessage::decode(DEFAULT_BASE_ID, &b), Err(CodecError::Flags { .. })));
    }

    #[test]
    fn inverted_copy_is_checked_bit_by_bit() {
        let n = msg(1).encode(DEFAULT_BASE_ID);
        let mut c = invert(&n);
        assert_eq!(check_inverse(&n, 0x1A1, &c), Ok(()));
        c[4] ^= 1;
        assert_eq!(check_inverse(&n, 0x1A1, &c), Err(CodecError::NotInverse { id: 0x1A1, byte: 4 }));
        // A copy equal to the normal frame (a stuck transmitter) is refused too.
        assert!(check_inverse(&n, 0x1A1, &n).is_err());
    }

    fn send(rx: &mut Receiver, m: SafetyMessage, t_ns: u64) -> Result<Option<SafetyMessage>, StreamError> {
        let n = m.encode(DEFAULT_BASE_ID);
        assert_eq!(rx.feed(DEFAULT_BASE_ID, &n, t_ns)?, None);
        rx.feed(DEFAULT_BASE_ID + 1, &invert(&n), t_ns + 100_000)
    }

    #[test]
    fn receiver_accepts_pairs_and_checks_the_counter() {
        let mut rx = Receiver::new(DEFAULT_BASE_ID, RECEIVER_TIMEOUT_MS);
        assert_eq!(send(&mut rx, msg(254), 0), Ok(Some(msg(254))));
        assert_eq!(send(&mut rx, msg(255), 20_000_000), Ok(Some(msg(255))));
        assert_eq!(send(&mut rx, msg(0), 40_000_000), Ok(Some(msg(0))), "counter wraps");
        assert_eq!(send(&mut rx, msg(0), 60_000_000), Err(StreamError::CounterRepeated { counter: 0 }));
        assert_eq!(send(&mut rx, msg(9), 80_000_000), Err(StreamError::CounterJump { from: 0, to: 9 }));
    }

    #[test]
    fn receiver_refuses_unpaired_and_late_copies() {
        let mut rx = Receiver::new(DEFAULT_BASE_ID, RECEIVER_TIMEOUT_MS);
        let n = msg(1).encode(DEFAULT_BASE_ID);
        assert_eq!(rx.feed(0x1A1, &invert(&n), 0), Ok(None), "a copy before anything was heard is ignored");
        send(&mut rx, msg(0), 0).unwrap();
        assert!(matches!(rx.feed(0x1A1, &invert(&n), 0), Err(StreamError::Unpaired(_))));
        rx.feed(0x1A0, &n, 0).unwrap();
        assert!(matches!(rx.feed(0x1A0, &n, 1), Err(StreamError::Unpaired(_))));
        assert!(matches!(rx.feed(0x1A1, &invert(&n), 50_000_000), Err(StreamError::Unpaired(_))));
        assert_eq!(rx.feed(0x123, &[1, 2], 0), Ok(None), "foreign ids are ignored");
    }

    #[test]
    fn receiver_times_out() {
        let mut rx = Receiver::new(DEFAULT_BASE_ID, RECEIVER_TIMEOUT_MS);
        assert!(rx.check_timeout(0, 99_000_000).is_ok());
        assert!(matches!(rx.check_timeout(0, 101_000_000), Err(StreamError::Timeout { timeout_ms: 100, .. })));
        send(&mut rx, msg(1), 150_000_000).unwrap();
        assert!(rx.check_timeout(0, 200_000_000).is_ok());
        assert!(rx.check_timeout(0, 260_000_000).is_err());
    }
}
