// Wire protocol codec; see protocol.h and docs/protocol.md.
#include "protocol.h"

#if defined(__AVR__)
#include <avr/pgmspace.h>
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
#if !defined(__AVR__)
const uint16_t CRC_TABLE[256] = {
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
#endif

#if defined(__AVR__)
// The same table split into low and high bytes, each on its own 256-byte flash page, for the
// assembler loop in crc16(): the index is then just the low byte of Z (16 cycles per byte instead
// of ~25 for pgm_read_word(&CRC_TABLE[i])). 512 bytes plus alignment padding, in flash.
const uint8_t CRC_LO[256] PROGMEM __attribute__((aligned(256))) = {
    0x00, 0x89, 0x12, 0x9B, 0x24, 0xAD, 0x36, 0xBF, 0x48, 0xC1, 0x5A, 0xD3, 0x6C, 0xE5, 0x7E, 0xF7,
    0x81, 0x08, 0x93, 0x1A, 0xA5, 0x2C, 0xB7, 0x3E, 0xC9, 0x40, 0xDB, 0x52, 0xED, 0x64, 0xFF, 0x76,
    0x02, 0x8B, 0x10, 0x99, 0x26, 0xAF, 0x34, 0xBD, 0x4A, 0xC3, 0x58, 0xD1, 0x6E, 0xE7, 0x7C, 0xF5,
    0x83, 0x0A, 0x91, 0x18, 0xA7, 0x2E, 0xB5, 0x3C, 0xCB, 0x42, 0xD9, 0x50, 0xEF, 0x66, 0xFD, 0x74,
    0x04, 0x8D, 0x16, 0x9F, 0x20, 0xA9, 0x32, 0xBB, 0x4C, 0xC5, 0x5E, 0xD7, 0x68, 0xE1, 0x7A, 0xF3,
    0x85, 0x0C, 0x97, 0x1E, 0xA1, 0x28, 0xB3, 0x3A, 0xCD, 0x44, 0xDF, 0x56, 0xE9, 0x60, 0xFB, 0x72,
    0x06, 0x8F, 0x14, 0x9D, 0x22, 0xAB, 0x30, 0xB9, 0x4E, 0xC7, 0x5C, 0xD5, 0x6A, 0xE3, 0x78, 0xF1,
    0x87, 0x0E, 0x95, 0x1C, 0xA3, 0x2A, 0xB1, 0x38, 0xCF, 0x46, 0xDD, 0x54, 0xEB, 0x62, 0xF9, 0x70,
    0x08, 0x81, 0x1A, 0x93, 0x2C, 0xA5, 0x3E, 0xB7, 0x40, 0xC9, 0x52, 0xDB, 0x64, 0xED, 0x76, 0xFF,
    0x89, 0x00, 0x9B, 0x12, 0xAD, 0x24, 0xBF, 0x36, 0xC1, 0x48, 0xD3, 0x5A, 0xE5, 0x6C, 0xF7, 0x7E,
    0x0A, 0x83, 0x18, 0x91, 0x2E, 0xA7, 0x3C, 0xB5, 0x42, 0xCB, 0x50, 0xD9, 0x66, 0xEF, 0x74, 0xFD,
    0x8B, 0x02, 0x99, 0x10, 0xAF, 0x26, 0xBD, 0x34, 0xC3, 0x4A, 0xD1, 0x58, 0xE7, 0x6E, 0xF5, 0x7C,
    0x0C, 0x85, 0x1E, 0x97, 0x28, 0xA1, 0x3A, 0xB3, 0x44, 0xCD, 0x56, 0xDF, 0x60, 0xE9, 0x72, 0xFB,
    0x8D, 0x04, 0x9F, 0x16, 0xA9, 0x20, 0xBB, 0x32, 0xC5, 0x4C, 0xD7, 0x5E, 0xE1, 0x68, 0xF3, 0x7A,
    0x0E, 0x87, 0x1C, 0x95, 0x2A, 0xA3, 0x38, 0xB1, 0x46, 0xCF, 0x54, 0xDD, 0x62, 0xEB, 0x70, 0xF9,
    0x8F, 0x06, 0x9D, 0x14, 0xAB, 0x22, 0xB9, 0x30, 0xC7, 0x4E, 0xD5, 0x5C, 0xE3, 0x6A, 0xF1, 0x78,
};
const uint8_t CRC_HI[256] PROGMEM __attribute__((aligned(256))) = {
    0x00, 0x11, 0x23, 0x32, 0x46, 0x57, 0x65, 0x74, 0x8C, 0x9D, 0xAF, 0xBE, 0xCA, 0xDB, 0xE9, 0xF8,
    0x10, 0x01, 0x33, 0x22, 0x56, 0x47, 0x75, 0x64, 0x9C, 0x8D, 0xBF, 0xAE, 0xDA, 0xCB, 0xF9, 0xE8,
    0x21, 0x30, 0x02, 0x13, 0x67, 0x76, 0x44, 0x55, 0xAD, 0xBC, 0x8E, 0x9F, 0xEB, 0xFA, 0xC8, 0xD9,
    0x31, 0x20, 0x12, 0x03, 0x77, 0x66, 0x54, 0x45, 0xBD, 0xAC, 0x9E, 0x8F, 0xFB, 0xEA, 0xD8, 0xC9,
    0x42, 0x53, 0x61, 0x70, 0x04, 0x15, 0x27, 0x36, 0xCE, 0xDF, 0xED, 0xFC, 0x88, 0x99, 0xAB, 0xBA,
    0x52, 0x43, 0x71, 0x60, 0x14, 0x05, 0x37, 0x26, 0xDE, 0xCF, 0xFD, 0xEC, 0x98, 0x89, 0xBB, 0xAA,
    0x63, 0x72, 0x40, 0x51, 0x25, 0x34, 0x06, 0x17, 0xEF, 0xFE, 0xCC, 0xDD, 0xA9, 0xB8, 0x8A, 0x9B,
    0x73, 0x62, 0x50, 0x41, 0x35, 0x24, 0x16, 0x07, 0xFF, 0xEE, 0xDC, 0xCD, 0xB9, 0xA8, 0x9A, 0x8B,
    0x84, 0x95, 0xA7, 0xB6, 0xC2, 0xD3, 0xE1, 0xF0, 0x08, 0x19, 0x2B, 0x3A, 0x4E, 0x5F, 0x6D, 0x7C,
    0x94, 0x85, 0xB7, 0xA6, 0xD2, 0xC3, 0xF1, 0xE0, 0x18, 0x09, 0x3B, 0x2A, 0x5E, 0x4F, 0x7D, 0x6C,
    0xA5, 0xB4, 0x86, 0x97, 0xE3, 0xF2, 0xC0, 0xD1, 0x29, 0x38, 0x0A, 0x1B, 0x6F, 0x7E, 0x4C, 0x5D,
    0xB5, 0xA4, 0x96, 0x87, 0xF3, 0xE2, 0xD0, 0xC1, 0x39, 0x28, 0x1A, 0x0B, 0x7F, 0x6E, 0x5C, 0x4D,
    0xC6, 0xD7, 0xE5, 0xF4, 0x80, 0x91, 0xA3, 0xB2, 0x4A, 0x5B, 0x69, 0x78, 0x0C, 0x1D, 0x2F, 0x3E,
    0xD6, 0xC7, 0xF5, 0xE4, 0x90, 0x81, 0xB3, 0xA2, 0x5A, 0x4B, 0x79, 0x68, 0x1C, 0x0D, 0x3F, 0x2E,
    0xE7, 0xF6, 0xC4, 0xD5, 0xA1, 0xB0, 0x82, 0x93, 0x6B, 0x7A, 0x48, 0x59, 0x2D, 0x3C, 0x0E, 0x1F,
    0xF7, 0xE6, 0xD4, 0xC5, 0xB1, 0xA0, 0x92, 0x83, 0x7B, 0x6A, 0x58, 0x49, 0x3D, 0x2C, 0x1E, 0x0F,
};
#endif

}  // namespace

// The loops below walk pointers rather than size_t indices: on the 8-bit AVR every 16-bit index
// costs register pairs and address arithmetic per byte.

uint16_t crc16(const uint8_t* data, size_t n) {
  // CRC-16/X-25 (PPP FCS-16, RFC 1662): reflected poly 0x8408, init 0xFFFF, xorout 0xFFFF.
  // crc = (crc >> 8) ^ T[(crc ^ byte) & 0xFF], i.e. lo' = hi ^ T_lo[i], hi' = T_hi[i].
#if defined(__AVR__)
  uint8_t lo = 0xFF;
  uint8_t hi = 0xFF;
#define IMRAC_CRC_STEP                    \
  "ld r30, %a[p]+\n\t"                   \
  "eor r30, %[lo]\n\t"                   \
  "ldi r31, hi8(%[tlo])\n\t"             \
  "lpm %[lo], Z\n\t"                     \
  "eor %[lo], %[hi]\n\t"                 \
  "ldi r31, hi8(%[thi])\n\t"             \
  "lpm %[hi], Z\n\t"
  if (n & 1) {
    asm volatile(IMRAC_CRC_STEP
                 : [lo] "+r"(lo), [hi] "+r"(hi), [p] "+x"(data)
                 : [tlo] "i"(CRC_LO), [thi] "i"(CRC_HI)
                 : "r30", "r31");
  }
  n >>= 1;
  if (n != 0) {  // two bytes per iteration: 15 cycles per byte
    asm volatile("1:\t" IMRAC_CRC_STEP IMRAC_CRC_STEP
                 "sbiw %[n], 1\n\t"
                 "brne 1b\n\t"
                 : [lo] "+r"(lo), [hi] "+r"(hi), [p] "+x"(data), [n] "+w"(n)
                 : [tlo] "i"(CRC_LO), [thi] "i"(CRC_HI)
                 : "r30", "r31");
  }
#undef IMRAC_CRC_STEP
  return static_cast<uint16_t>(~((static_cast<uint16_t>(hi) << 8) | lo));
#else
  uint16_t crc = 0xFFFF;
  for (const uint8_t* const end = data + n; data != end; ++data) {
    crc = static_cast<uint16_t>((crc >> 8) ^ CRC_TABLE[static_cast<uint8_t>(crc ^ *data)]);
  }
  return static_cast<uint16_t>(crc ^ 0xFFFF);
#endif
}

size_t cobs_encode(const uint8_t* in, size_t n, uint8_t* out) {
  uint8_t* code_at = out;
  uint8_t* w = out + 1;
  uint8_t code = 1;
  for (const uint8_t* const end = in + n; in != end;) {
    const uint8_t b = *in++;
    if (b == 0) {
      *code_at = code;
      code_at = w++;
      code = 1;
      continue;
    }
    *w++ = b;
    ++code;
    if (code == 0xFF && in != end) {
      *code_at = code;
      code_at = w++;
      code = 1;
    }
  }
  *code_at = code;
  return static_cast<size_t>(w - out);
}

Error cobs_decode(const uint8_t* in, size_t n, uint8_t* out, size_t cap, size_t* out_len) {
  const uint8_t* const in_end = in + n;
  uint8_t* w = out;
  uint8_t* const out_end = out + cap;
  *out_len = 0;
  while (in != in_end) {
    const uint8_t code = *in;
    if (code == 0) return ERR_COBS;
    if (code > static_cast<size_t>(in_end - in)) return ERR_COBS;
    const uint8_t* const block_end = in + code;
    for (++in; in != block_end; ++in) {
      if (*in == 0) return ERR_COBS;
      if (w == out_end) return ERR_LENGTH;
      *w++ = *in;
    }
    if (code != 0xFF && in != in_end) {
      if (w == out_end) return ERR_LENGTH;
      *w++ = 0;
    }
  }
  *out_len = static_cast<size_t>(w - out);
  return ERR_NONE;
}

namespace {

// cobs_decode() for n <= MAX_FRAME_LEN into out[MAX_FRAME_LEN] (decode()'s case; the output is
// never longer than the input, so it cannot overflow), with 8-bit counters: the same results.
Error cobs_decode_small(const uint8_t* in, uint8_t n, uint8_t* out, uint8_t* out_len) {
  uint8_t* w = out;
  *out_len = 0;
  while (n != 0) {
    const uint8_t code = *in++;
    if (code == 0 || code > n) return ERR_COBS;
    n = static_cast<uint8_t>(n - code);
    for (uint8_t k = static_cast<uint8_t>(code - 1); k != 0; --k) {
      const uint8_t b = *in++;
      if (b == 0) return ERR_COBS;
      *w++ = b;
    }
    if (code != 0xFF && n != 0) *w++ = 0;
  }
  *out_len = static_cast<uint8_t>(w - out);
  return ERR_NONE;
}

}  // namespace

namespace {

void put_u16(uint8_t* p, uint16_t v) {
  p[0] = static_cast<uint8_t>(v);
  p[1] = static_cast<uint8_t>(v >> 8);
}

// Constant shifts only: a variable 32-bit shift is a loop of up to 24 single-bit shifts on the AVR.
void put_u32(uint8_t* p, uint32_t v) {
  p[0] = static_cast<uint8_t>(v);
  p[1] = static_cast<uint8_t>(v >> 8);
  p[2] = static_cast<uint8_t>(v >> 16);
  p[3] = static_cast<uint8_t>(v >> 24);
}

uint16_t get_u16(const uint8_t* p) {
  return static_cast<uint16_t>(p[0] | (static_cast<uint16_t>(p[1]) << 8));
}

uint32_t get_u32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | (static_cast<uint32_t>(p[1]) << 8) |
         (static_cast<uint32_t>(p[2]) << 16) | (static_cast<uint32_t>(p[3]) << 24);
}

}  // namespace

namespace {

void put_header(uint8_t* raw, uint8_t type, uint16_t seq) {
  raw[0] = VERSION;
  raw[1] = type;
  put_u16(raw + 2, seq);
}

// The frame's header and payload are at out[1 .. body]: append the CRC, COBS-encode in place
// (each zero becomes the distance to the next zero or the end; raw frames are < 254 bytes, so
// there is exactly one code byte more, at out[0], and no 0xFF block) and the delimiter. The same
// bytes as cobs_encode() into a separate buffer, without the copy.
size_t finish_frame(uint8_t* out, size_t body) {
  uint8_t* const raw = out + 1;
  put_u16(raw + body, crc16(raw, body));
  const uint8_t len = static_cast<uint8_t>(body + CRC_LEN);
  uint8_t* code = out;
  uint8_t dist = 1;
  uint8_t* p = raw;
  for (uint8_t i = len; i != 0; --i, ++p) {
    if (*p == 0) {
      *code = dist;
      code = p;
      dist = 1;
    } else {
      ++dist;
    }
  }
  *code = dist;
  *p = 0;
  return static_cast<size_t>(len) + 2;
}

}  // namespace

size_t encode_status(uint16_t seq, uint32_t t_us, uint16_t ack_seq, uint16_t faults,
                     const int32_t counts[NUM_MOTORS], const Motor applied[NUM_MOTORS],
                     uint8_t* out, size_t cap) {
  if (cap < MAX_WIRE_LEN) return 0;
  uint8_t* const raw = out + 1;
  put_header(raw, MSG_STATUS, seq);
  uint8_t* const p = raw + HEADER_LEN;
  put_u32(p, t_us);
  put_u16(p + 4, ack_seq);
  put_u16(p + 6, faults);
  for (uint8_t m = 0; m < NUM_MOTORS; ++m) {
    put_u32(p + 8 + 4 * m, static_cast<uint32_t>(counts[m]));
    p[24 + 2 * m] = applied[m].duty;
    p[25 + 2 * m] = applied[m].direction;
  }
  return finish_frame(out, HEADER_LEN + STATUS_PAYLOAD_LEN);
}

size_t encode_status(uint16_t seq, const Status& s, uint8_t* out, size_t cap) {
  return encode_status(seq, s.t_us, s.ack_seq, s.faults, s.counts, s.applied, out, cap);
}

size_t encode(const Message& msg, uint8_t* out, size_t cap) {
  if (msg.type == MSG_STATUS) return encode_status(msg.seq, msg.status, out, cap);
  size_t payload_len;
  if (msg.type == MSG_COMMAND) {
    payload_len = COMMAND_PAYLOAD_LEN;
  } else if (msg.type == MSG_HEARTBEAT) {
    payload_len = 0;
  } else {
    return 0;
  }
  if (cap < HEADER_LEN + payload_len + CRC_LEN + 2) return 0;
  uint8_t* const raw = out + 1;
  put_header(raw, msg.type, msg.seq);
  uint8_t* const p = raw + HEADER_LEN;
  if (msg.type == MSG_COMMAND) {
    for (uint8_t m = 0; m < NUM_MOTORS; ++m) {
      p[2 * m] = msg.command.motor[m].duty;
      p[2 * m + 1] = msg.command.motor[m].direction;
    }
    p[8] = msg.command.flags;
  }
  return finish_frame(out, HEADER_LEN + payload_len);
}

Error decode(const uint8_t* frame, size_t n, Message* out) {
  if (n > 0 && frame[n - 1] == 0) --n;
  if (n > MAX_FRAME_LEN) return ERR_LENGTH;
  uint8_t raw[MAX_FRAME_LEN];
  uint8_t len = 0;
  Error e = cobs_decode_small(frame, static_cast<uint8_t>(n), raw, &len);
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
  // Values first, so that *out is written only for a valid frame, and directly (no temporary).
  if (type == MSG_COMMAND) {
    if (p[8] & static_cast<uint8_t>(~CMD_FLAG_ENABLE)) return ERR_VALUE;
    for (uint8_t k = 0; k < NUM_MOTORS; ++k) {
      if (p[2 * k + 1] > 1) return ERR_VALUE;
    }
  } else if (type == MSG_STATUS) {
    for (uint8_t k = 0; k < NUM_MOTORS; ++k) {
      if (p[25 + 2 * k] > 1) return ERR_VALUE;
    }
  }
  *out = Message();
  out->type = type;
  out->seq = get_u16(raw + 2);
  if (type == MSG_COMMAND) {
    for (uint8_t k = 0; k < NUM_MOTORS; ++k) {
      out->command.motor[k].duty = p[2 * k];
      out->command.motor[k].direction = p[2 * k + 1];
    }
    out->command.flags = p[8];
  } else if (type == MSG_STATUS) {
    out->status.t_us = get_u32(p);
    out->status.ack_seq = get_u16(p + 4);
    out->status.faults = get_u16(p + 6);
    for (uint8_t k = 0; k < NUM_MOTORS; ++k) {
      out->status.counts[k] = static_cast<int32_t>(get_u32(p + 8 + 4 * k));
      out->status.applied[k].duty = p[24 + 2 * k];
      out->status.applied[k].direction = p[25 + 2 * k];
    }
  }
  return ERR_NONE;
}

FrameReader::FrameReader() : len_(0), overflow_(false), error_(ERR_NONE) {}

FrameReader::Result FrameReader::feed_rest(uint8_t byte, Message* out) {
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
