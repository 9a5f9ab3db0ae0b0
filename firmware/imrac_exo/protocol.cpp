// Wire protocol codec; see protocol.h and docs/protocol.md.
#include "protocol.h"

#if defined(__AVR__)
#include <avr/pgmspace.h>
#define IMRAC_PROGMEM PROGMEM
#else
#define IMRAC_PROGMEM
#endif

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

namespace {

// CRC-16/X-25 byte table: CRC_TABLE[i] is the reflected register (poly 0x8408) after shifting byte
// i through it; the same table as RFC 1662's fcstab. 512 bytes: on the AVR it stays in flash
// (PROGMEM) instead of taking 512 of the Mega's 8 KiB of RAM.
const uint16_t CRC_TABLE[256] IMRAC_PROGMEM = {
    0x0000, 0x1189, 0x2312, 0x329B, 0x4624, 0x57AD, 0x6536, 0x74BF,
    0x8C48, 0x9DC1, 0xAF5A, 0xBED3, 0xCA6C, 0xDBE5, 0xE97E, 0xF8F7,
    0x1081, 0x0108, 0x3393, 0x221A, 0x56A5, 0x472C, 0x75B7, 0x643E,
    0x9CC9, 0x8D40, 0xBFDB, 0xAE52, 0xDAED, 0xCB64, 0xF9FF, 0xE876,
    0x2102, 0x308B, 0x0210, 0x1399, 0x6726, 0x76AF, 0x4434, 0x55BD,
    0xAD4A, 0xBCC3, 0x8E58, 0x9FD1, 0xEB6E, 0xFAE7, 0xC87C, 0xD9F5,
    0x3183, 0x200A, 0x1291, 0x0318, 0x77A7, 0x662E, 0x54B5, 0x453C,
    0xBDCB, 0xAC42, 0x9ED9, 0x8F50, 0xFBEF, 0xEA66, 0xD8FD, 0xC974,
    0x4204, 0x538D, 0x6116, 0x709F, 0x0420, 0x15A9, 0x2732, 0x36BB,
    0xCE4C, 0xDFC5, 0xED5E, 0xFCD7, 0x8868, 0x99E1, 0xAB7A, 0xBAF3,
    0x5285, 0x430C, 0x7197, 0x601E, 0x14A1, 0x0528, 0x37B3, 0x263A,
    0xDECD, 0xCF44, 0xFDDF, 0xEC56, 0x98E9, 0x8960, 0xBBFB, 0xAA72,
    0x6306, 0x728F, 0x4014, 0x519D, 0x2522, 0x34AB, 0x0630, 0x17B9,
    0xEF4E, 0xFEC7, 0xCC5C, 0xDDD5, 0xA96A, 0xB8E3, 0x8A78, 0x9BF1,
    0x7387, 0x620E, 0x5095, 0x411C, 0x35A3, 0x242A, 0x16B1, 0x0738,
    0xFFCF, 0xEE46, 0xDCDD, 0xCD54, 0xB9EB, 0xA862, 0x9AF9, 0x8B70,
    0x8408, 0x9581, 0xA71A, 0xB693, 0xC22C, 0xD3A5, 0xE13E, 0xF0B7,
    0x0840, 0x19C9, 0x2B52, 0x3ADB, 0x4E64, 0x5FED, 0x6D76, 0x7CFF,
    0x9489, 0x8500, 0xB79B, 0xA612, 0xD2AD, 0xC324, 0xF1BF, 0xE036,
    0x18C1, 0x0948, 0x3BD3, 0x2A5A, 0x5EE5, 0x4F6C, 0x7DF7, 0x6C7E,
    0xA50A, 0xB483, 0x8618, 0x9791, 0xE32E, 0xF2A7, 0xC03C, 0xD1B5,
    0x2942, 0x38CB, 0x0A50, 0x1BD9, 0x6F66, 0x7EEF, 0x4C74, 0x5DFD,
    0xB58B, 0xA402, 0x9699, 0x8710, 0xF3AF, 0xE226, 0xD0BD, 0xC134,
    0x39C3, 0x284A, 0x1AD1, 0x0B58, 0x7FE7, 0x6E6E, 0x5CF5, 0x4D7C,
    0xC60C, 0xD785, 0xE51E, 0xF497, 0x8028, 0x91A1, 0xA33A, 0xB2B3,
    0x4A44, 0x5BCD, 0x6956, 0x78DF, 0x0C60, 0x1DE9, 0x2F72, 0x3EFB,
    0xD68D, 0xC704, 0xF59F, 0xE416, 0x90A9, 0x8120, 0xB3BB, 0xA232,
    0x5AC5, 0x4B4C, 0x79D7, 0x685E, 0x1CE1, 0x0D68, 0x3FF3, 0x2E7A,
    0xE70E, 0xF687, 0xC41C, 0xD595, 0xA12A, 0xB0A3, 0x8238, 0x93B1,
    0x6B46, 0x7ACF, 0x4854, 0x59DD, 0x2D62, 0x3CEB, 0x0E70, 0x1FF9,
    0xF78F, 0xE606, 0xD49D, 0xC514, 0xB1AB, 0xA022, 0x92B9, 0x8330,
    0x7BC7, 0x6A4E, 0x58D5, 0x495C, 0x3DE3, 0x2C6A, 0x1EF1, 0x0F78
};

inline uint16_t crc_table(uint8_t i) {
#if defined(__AVR__)
  return pgm_read_word(&CRC_TABLE[i]);
#else
  return CRC_TABLE[i];
#endif
}

}  // namespace

uint16_t crc16(const uint8_t* data, size_t n) {
  // CRC-16/X-25 (PPP FCS-16, RFC 1662): reflected poly 0x8408, init 0xFFFF, xorout 0xFFFF.
  uint16_t crc = 0xFFFF;
  for (size_t i = 0; i < n; ++i) {
    crc = static_cast<uint16_t>((crc >> 8) ^ crc_table(static_cast<uint8_t>(crc ^ data[i])));
  }
  return static_cast<uint16_t>(crc ^ 0xFFFF);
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
