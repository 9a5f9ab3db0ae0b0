// Wire protocol codec shared by the firmware and its host-side unit test.
//
// Plain C++ (no Arduino headers, no STL, no heap, no exceptions) so that it builds both with
// avr-g++ for the Mega 2560 and with g++ on the host. Specification: docs/protocol.md; Python twin:
// src/imrac/hw/protocol.py; shared test vectors: tests/vectors/protocol_vectors.json.
//
// Frame on the wire: COBS(version u8 | type u8 | seq u16 LE | payload | crc16 u16 LE) 0x00,
// CRC-16/X-25 over version..payload (see crc16 below).
#ifndef IMRAC_PROTOCOL_H
#define IMRAC_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

namespace imrac {
namespace proto {

const uint8_t VERSION = 1;
const uint8_t NUM_MOTORS = 4;  // left hip, left knee, right hip, right knee
const size_t HEADER_LEN = 4;
const size_t CRC_LEN = 2;
const size_t COMMAND_PAYLOAD_LEN = 9;
const size_t STATUS_PAYLOAD_LEN = 32;
const size_t MAX_RAW_LEN = HEADER_LEN + STATUS_PAYLOAD_LEN + CRC_LEN;  // 38
const size_t MAX_FRAME_LEN = 64;  // stuffed bytes a FrameReader buffers (delimiter excluded)
const size_t MAX_WIRE_LEN = MAX_RAW_LEN + 2;  // 40: COBS code byte + delimiter

enum MsgType { MSG_COMMAND = 0x01, MSG_HEARTBEAT = 0x02, MSG_STATUS = 0x81 };

const uint8_t CMD_FLAG_ENABLE = 0x01;  // other COMMAND flag bits are reserved, must be 0

// Status.faults bits.
const uint16_t FAULT_WATCHDOG = 0x0001;
const uint16_t FAULT_ESTOP = 0x0002;
const uint16_t FAULT_BAD_CRC = 0x0004;
const uint16_t FAULT_BAD_FRAME = 0x0008;
const uint16_t FAULT_OVERCURRENT = 0x0010;  // reserved

// Decode outcome; same classification and check order as the Python codec.
enum Error {
  ERR_NONE = 0,
  ERR_COBS,     // zero inside the frame or a block past its end
  ERR_LENGTH,   // < 6 raw bytes, payload size wrong for the type, or frame > MAX_FRAME_LEN
  ERR_CRC,      // CRC mismatch
  ERR_VERSION,  // version != VERSION
  ERR_TYPE,     // unknown message type
  ERR_VALUE     // direction not 0/1 or reserved COMMAND flag set
};

const char* error_name(Error e);  // "none", "cobs", "length", "crc", "version", "type", "value"

struct Motor {
  uint8_t duty;       // 0..255
  uint8_t direction;  // 0 = positive voltage, 1 = negative
};

struct Command {
  Motor motor[NUM_MOTORS];
  uint8_t flags;  // bit 0: enable
};

struct Status {
  uint32_t t_us;     // MCU timestamp, microseconds
  uint16_t ack_seq;  // seq of the last valid host frame
  uint16_t faults;   // FAULT_* bits
  int32_t counts[NUM_MOTORS];
  Motor applied[NUM_MOTORS];
};

struct Message {
  uint8_t type;  // MsgType
  uint16_t seq;
  Command command;  // valid if type == MSG_COMMAND
  Status status;    // valid if type == MSG_STATUS
};

// CRC-16/X-25, a.k.a. CRC-16/IBM-SDLC: the HDLC/PPP FCS-16 of RFC 1662. Poly 0x1021 reflected
// (0x8408), init 0xFFFF, refin/refout, xorout 0xFFFF; check value crc16("123456789") = 0x906E.
// Sent low byte first, which matches the UART's LSB-first bit order, so every error burst of up to
// 16 bits on the line is detected. Table-driven (table in flash on the AVR).
uint16_t crc16(const uint8_t* data, size_t n);

// Canonical COBS without delimiter. `out` needs n + n / 254 + 1 bytes. Returns bytes written.
size_t cobs_encode(const uint8_t* in, size_t n, uint8_t* out);

// Decode COBS (no delimiter) into out[cap]. Returns ERR_NONE, ERR_COBS, or ERR_LENGTH if the
// result does not fit; *out_len receives the decoded length.
Error cobs_decode(const uint8_t* in, size_t n, uint8_t* out, size_t cap, size_t* out_len);

// Encode a message as a full frame including the trailing 0x00. Returns the frame length, or 0 if
// `cap` is too small or the type is unknown. MAX_WIRE_LEN bytes always suffice.
size_t encode(const Message& msg, uint8_t* out, size_t cap);

// encode() of a STATUS (seq, s), without building a Message: always MAX_WIRE_LEN bytes, or 0 if
// cap < MAX_WIRE_LEN.
size_t encode_status(uint16_t seq, const Status& s, uint8_t* out, size_t cap);
// The same from the fields (no Status to fill first).
size_t encode_status(uint16_t seq, uint32_t t_us, uint16_t ack_seq, uint16_t faults,
                     const int32_t counts[NUM_MOTORS], const Motor applied[NUM_MOTORS],
                     uint8_t* out, size_t cap);

// Decode one stuffed frame, with or without its single trailing 0x00.
Error decode(const uint8_t* frame, size_t n, Message* out);

// Byte-at-a-time stream splitter; resynchronises on the next 0x00 after garbage.
class FrameReader {
 public:
  enum Result { PENDING, MESSAGE, ERROR };
  FrameReader();
  // Feed one byte. MESSAGE: *out holds a decoded message. ERROR: see last_error().
  // Empty frames (consecutive delimiters) yield PENDING. Inline for the common case, a byte
  // inside a frame being buffered.
  Result feed(uint8_t byte, Message* out) {
    if (byte != 0 && !overflow_ && len_ < MAX_FRAME_LEN) {
      buf_[len_++] = byte;
      return PENDING;
    }
    return feed_rest(byte, out);
  }
  Error last_error() const { return error_; }

 private:
  Result feed_rest(uint8_t byte, Message* out);

  uint8_t buf_[MAX_FRAME_LEN];
  uint8_t len_;  // <= MAX_FRAME_LEN (64)
  bool overflow_;
  Error error_;
};

}  // namespace proto
}  // namespace imrac

#endif  // IMRAC_PROTOCOL_H
