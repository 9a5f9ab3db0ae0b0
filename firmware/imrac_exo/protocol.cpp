// Wire protocol codec; see protocol.h and docs/protocol.md.
#include "protocol.h"

namespace imrac {
namespace proto {

const char* error_name(Error e) {
  switch (e) {
    case ERR_NONE: return "none";
    case ERR_COBS: return "cobs";
    case ERR_LENGTH: return "length";
    case ERR_CRC: return "crc";
    case ERR_VERSION: return "version";
    case ERR_TYPE: return "type";
    case ERR_VALUE: return "value";
  }
  return "unknown";
}

uint16_t crc16(const uint8_t* data, size_t n) {
  // CRC-16/CCITT-FALSE, bitwise (no 512-byte table in the Mega's 8 KiB of RAM).
  uint16_t crc = 0xFFFF;
  for (size_t i = 0; i < n; ++i) {
    crc = static_cast<uint16_t>(crc ^ (static_cast<uint16_t>(data[i]) << 8));
    for (uint8_t b = 0; b < 8; ++b) {
      crc = (crc & 0x8000) ? static_cast<uint16_t>((crc << 1) ^ 0x1021)
                           : static_cast<uint16_t>(crc << 1);
    }
  }
  return crc;
}

size_t cobs_encode(const uint8_t* in, size_t n, uint8_t* out) {
  size_t code_at = 0;
  size_t w = 1;
  uint8_t code = 1;
  for (size_t i = 0; i < n; ++i) {
    if (in[i] == 0) {
      out[code_at] = code;
      code_at = w++;
      code = 1;
      continue;
    }
    out[w++] = in[i];
    ++code;
    if (code == 0xFF && i + 1 < n) {
      out[code_at] = code;
      code_at = w++;
      code = 1;
    }
  }
  out[code_at] = code;
  return w;
}

Error cobs_decode(const uint8_t* in, size_t n, uint8_t* out, size_t cap, size_t* out_len) {
  size_t i = 0;
  size_t w = 0;
  *out_len = 0;
  while (i < n) {
    const uint8_t code = in[i];
    if (code == 0) return ERR_COBS;
    const size_t end = i + code;
    if (end > n) return ERR_COBS;
    for (size_t j = i + 1; j < end; ++j) {
      if (in[j] == 0) return ERR_COBS;
      if (w >= cap) return ERR_LENGTH;
      out[w++] = in[j];
    }
    i = end;
    if (code != 0xFF && i < n) {
      if (w >= cap) return ERR_LENGTH;
      out[w++] = 0;
    }
  }
  *out_len = w;
  return ERR_NONE;
}

namespace {

void put_u16(uint8_t* p, uint16_t v) {
  p[0] = static_cast<uint8_t>(v);
  p[1] = static_cast<uint8_t>(v >> 8);
}

void put_u32(uint8_t* p, uint32_t v) {
  for (uint8_t k = 0; k < 4; ++k) p[k] = static_cast<uint8_t>(v >> (8 * k));
}

uint16_t get_u16(const uint8_t* p) {
  return static_cast<uint16_t>(p[0] | (static_cast<uint16_t>(p[1]) << 8));
}

uint32_t get_u32(const uint8_t* p) {
  uint32_t v = 0;
  for (uint8_t k = 0; k < 4; ++k) v |= static_cast<uint32_t>(p[k]) << (8 * k);
  return v;
}

}  // namespace

size_t encode(const Message& msg, uint8_t* out, size_t cap) {
  uint8_t raw[MAX_RAW_LEN];
  size_t payload_len;
  uint8_t* p = raw + HEADER_LEN;
  if (msg.type == MSG_COMMAND) {
    payload_len = COMMAND_PAYLOAD_LEN;
    for (uint8_t m = 0; m < NUM_MOTORS; ++m) {
      p[2 * m] = msg.command.motor[m].duty;
      p[2 * m + 1] = msg.command.motor[m].direction;
    }
    p[8] = msg.command.flags;
  } else if (msg.type == MSG_HEARTBEAT) {
    payload_len = 0;
  } else if (msg.type == MSG_STATUS) {
    payload_len = STATUS_PAYLOAD_LEN;
    const Status& s = msg.status;
    put_u32(p, s.t_us);
    put_u16(p + 4, s.ack_seq);
    put_u16(p + 6, s.faults);
    for (uint8_t m = 0; m < NUM_MOTORS; ++m) {
      put_u32(p + 8 + 4 * m, static_cast<uint32_t>(s.counts[m]));
      p[24 + 2 * m] = s.applied[m].duty;
      p[25 + 2 * m] = s.applied[m].direction;
    }
  } else {
    return 0;
  }
  raw[0] = VERSION;
  raw[1] = msg.type;
  put_u16(raw + 2, msg.seq);
  const size_t body = HEADER_LEN + payload_len;
  put_u16(raw + body, crc16(raw, body));
  const size_t raw_len = body + CRC_LEN;
  if (cap < raw_len + 2) return 0;  // raw_len < 254: exactly one COBS code byte, then 0x00
  const size_t w = cobs_encode(raw, raw_len, out);
  out[w] = 0;
  return w + 1;
}

Error decode(const uint8_t* frame, size_t n, Message* out) {
  if (n > 0 && frame[n - 1] == 0) --n;
  if (n > MAX_FRAME_LEN) return ERR_LENGTH;
  uint8_t raw[MAX_FRAME_LEN];
  size_t len = 0;
  Error e = cobs_decode(frame, n, raw, sizeof raw, &len);
  if (e != ERR_NONE) return e;
  if (len < HEADER_LEN + CRC_LEN) return ERR_LENGTH;
  if (get_u16(raw + len - CRC_LEN) != crc16(raw, len - CRC_LEN)) return ERR_CRC;
  if (raw[0] != VERSION) return ERR_VERSION;
  const uint8_t type = raw[1];
  size_t expected;
  if (type == MSG_COMMAND) {
    expected = COMMAND_PAYLOAD_LEN;
  } else if (type == MSG_HEARTBEAT) {
    expected = 0;
  } else if (type == MSG_STATUS) {
    expected = STATUS_PAYLOAD_LEN;
  } else {
    return ERR_TYPE;
  }
  if (len - HEADER_LEN - CRC_LEN != expected) return ERR_LENGTH;
  const uint8_t* p = raw + HEADER_LEN;
  Message m = Message();
  m.type = type;
  m.seq = get_u16(raw + 2);
  if (type == MSG_COMMAND) {
    if (p[8] & static_cast<uint8_t>(~CMD_FLAG_ENABLE)) return ERR_VALUE;
    for (uint8_t k = 0; k < NUM_MOTORS; ++k) {
      if (p[2 * k + 1] > 1) return ERR_VALUE;
      m.command.motor[k].duty = p[2 * k];
      m.command.motor[k].direction = p[2 * k + 1];
    }
    m.command.flags = p[8];
  } else if (type == MSG_STATUS) {
    m.status.t_us = get_u32(p);
    m.status.ack_seq = get_u16(p + 4);
    m.status.faults = get_u16(p + 6);
    for (uint8_t k = 0; k < NUM_MOTORS; ++k) {
      m.status.counts[k] = static_cast<int32_t>(get_u32(p + 8 + 4 * k));
      if (p[25 + 2 * k] > 1) return ERR_VALUE;
      m.status.applied[k].duty = p[24 + 2 * k];
      m.status.applied[k].direction = p[25 + 2 * k];
    }
  }
  *out = m;
  return ERR_NONE;
}

FrameReader::FrameReader() : len_(0), overflow_(false), error_(ERR_NONE) {}

FrameReader::Result FrameReader::feed(uint8_t byte, Message* out) {
  if (byte != 0) {
    if (!overflow_) {
      if (len_ < MAX_FRAME_LEN) {
        buf_[len_++] = byte;
      } else {
        overflow_ = true;
        len_ = 0;
      }
    }
    return PENDING;
  }
  const bool overflow = overflow_;
  const size_t len = len_;
  overflow_ = false;
  len_ = 0;
  if (overflow) {
    error_ = ERR_LENGTH;
    return ERROR;
  }
  if (len == 0) return PENDING;
  error_ = decode(buf_, len, out);
  return error_ == ERR_NONE ? MESSAGE : ERROR;
}

}  // namespace proto
}  // namespace imrac
