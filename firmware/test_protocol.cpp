// Host-side unit test of the protocol codec against the shared test vectors.
//
//   g++ -std=c++17 -Wall -Wextra -Werror firmware/test_protocol.cpp firmware/imrac_exo/protocol.cpp
//       -o /tmp/test_protocol && /tmp/test_protocol tests/vectors/protocol_vectors.json
//
// tests/test_protocol.py builds and runs this. Plain C++17, no Arduino headers. The JSON reader
// below handles exactly what the vector file uses: objects, arrays, strings without escapes,
// integers and booleans.
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "imrac_exo/protocol.h"

namespace {

using namespace imrac::proto;

// ---- minimal JSON -------------------------------------------------------------------------
struct Json {
  enum Kind { NUL, BOOL, INT, STR, ARR, OBJ } kind = NUL;
  long long num = 0;
  bool b = false;
  std::string str;
  std::vector<Json> arr;
  std::map<std::string, Json> obj;

  const Json& operator[](const std::string& key) const {
    auto it = obj.find(key);
    if (kind != OBJ || it == obj.end()) {
      std::fprintf(stderr, "missing JSON key '%s'\n", key.c_str());
      std::exit(2);
    }
    return it->second;
  }
};

class Parser {
 public:
  explicit Parser(const std::string& s) : s_(s) {}
  Json parse() {
    Json v = value();
    ws();
    if (i_ != s_.size()) fail("trailing data");
    return v;
  }

 private:
  const std::string& s_;
  size_t i_ = 0;

  [[noreturn]] void fail(const char* what) {
    std::fprintf(stderr, "JSON parse error at offset %zu: %s\n", i_, what);
    std::exit(2);
  }
  void ws() {
    while (i_ < s_.size() && (s_[i_] == ' ' || s_[i_] == '\n' || s_[i_] == '\r' || s_[i_] == '\t'))
      ++i_;
  }
  void expect(char c) {
    ws();
    if (i_ >= s_.size() || s_[i_] != c) fail("unexpected character");
    ++i_;
  }
  bool accept(char c) {
    ws();
    if (i_ < s_.size() && s_[i_] == c) {
      ++i_;
      return true;
    }
    return false;
  }
  bool literal(const char* word) {
    const std::string w(word);
    if (s_.compare(i_, w.size(), w) == 0) {
      i_ += w.size();
      return true;
    }
    return false;
  }
  std::string string() {
    expect('"');
    std::string out;
    while (i_ < s_.size() && s_[i_] != '"') {
      if (s_[i_] == '\\') fail("escapes are not supported");
      out += s_[i_++];
    }
    if (i_ >= s_.size()) fail("unterminated string");
    ++i_;
    return out;
  }
  Json value() {
    ws();
    if (i_ >= s_.size()) fail("unexpected end");
    Json v;
    const char c = s_[i_];
    if (c == '{') {
      ++i_;
      v.kind = Json::OBJ;
      if (accept('}')) return v;
      do {
        std::string key = string();
        expect(':');
        v.obj[key] = value();
      } while (accept(','));
      expect('}');
    } else if (c == '[') {
      ++i_;
      v.kind = Json::ARR;
      if (accept(']')) return v;
      do {
        v.arr.push_back(value());
      } while (accept(','));
      expect(']');
    } else if (c == '"') {
      v.kind = Json::STR;
      v.str = string();
    } else if (literal("true")) {
      v.kind = Json::BOOL;
      v.b = true;
    } else if (literal("false")) {
      v.kind = Json::BOOL;
    } else if (literal("null")) {
    } else if (c == '-' || (c >= '0' && c <= '9')) {
      size_t used = 0;
      v.kind = Json::INT;
      v.num = std::stoll(s_.substr(i_, 24), &used);
      i_ += used;
    } else {
      fail("unexpected value");
    }
    return v;
  }
};

// ---- helpers ------------------------------------------------------------------------------
std::vector<uint8_t> unhex(const std::string& h) {
  std::vector<uint8_t> out;
  for (size_t i = 0; i + 1 < h.size(); i += 2)
    out.push_back(static_cast<uint8_t>(std::stoul(h.substr(i, 2), nullptr, 16)));
  return out;
}

std::string hex(const uint8_t* p, size_t n) {
  static const char* digits = "0123456789abcdef";
  std::string out;
  for (size_t i = 0; i < n; ++i) {
    out += digits[p[i] >> 4];
    out += digits[p[i] & 15];
  }
  return out;
}

// CRC-16/X-25 one bit at a time (no table, no final xor), LSB first, reflected poly 0x8408.
uint16_t crc_register(const uint8_t* p, size_t n, uint16_t crc = 0xFFFF) {
  for (size_t i = 0; i < n; ++i) {
    for (int k = 0; k < 8; ++k) {
      const bool feedback = ((crc ^ (p[i] >> k)) & 1) != 0;
      crc = static_cast<uint16_t>(crc >> 1);
      if (feedback) crc ^= 0x8408;
    }
  }
  return crc;
}

int checks = 0;
int failures = 0;

void check(bool ok, const std::string& what) {
  ++checks;
  if (!ok) {
    ++failures;
    std::fprintf(stderr, "FAIL: %s\n", what.c_str());
  }
}

Message message_of(const Json& v) {
  Message m = Message();
  const std::string type = v["type"].str;
  const Json& f = v["fields"];
  m.seq = static_cast<uint16_t>(v["seq"].num);
  if (type == "COMMAND") {
    m.type = MSG_COMMAND;
    for (size_t k = 0; k < NUM_MOTORS; ++k) {
      m.command.motor[k].duty = static_cast<uint8_t>(f["duty"].arr.at(k).num);
      m.command.motor[k].direction = static_cast<uint8_t>(f["direction"].arr.at(k).num);
    }
    m.command.flags = f["enable"].b ? CMD_FLAG_ENABLE : 0;
  } else if (type == "HEARTBEAT") {
    m.type = MSG_HEARTBEAT;
  } else if (type == "STATUS") {
    m.type = MSG_STATUS;
    m.status.t_us = static_cast<uint32_t>(f["t_us"].num);
    m.status.ack_seq = static_cast<uint16_t>(f["ack_seq"].num);
    m.status.faults = static_cast<uint16_t>(f["faults"].num);
    for (size_t k = 0; k < NUM_MOTORS; ++k) {
      m.status.counts[k] = static_cast<int32_t>(f["counts"].arr.at(k).num);
      m.status.applied[k].duty = static_cast<uint8_t>(f["duty"].arr.at(k).num);
      m.status.applied[k].direction = static_cast<uint8_t>(f["direction"].arr.at(k).num);
    }
  } else {
    std::fprintf(stderr, "unknown type %s in vectors\n", type.c_str());
    std::exit(2);
  }
  return m;
}

bool same(const Message& a, const Message& b) {
  if (a.type != b.type || a.seq != b.seq) return false;
  if (a.type == MSG_COMMAND) {
    if (a.command.flags != b.command.flags) return false;
    for (size_t k = 0; k < NUM_MOTORS; ++k)
      if (a.command.motor[k].duty != b.command.motor[k].duty ||
          a.command.motor[k].direction != b.command.motor[k].direction)
        return false;
  } else if (a.type == MSG_STATUS) {
    const Status& x = a.status;
    const Status& y = b.status;
    if (x.t_us != y.t_us || x.ack_seq != y.ack_seq || x.faults != y.faults) return false;
    for (size_t k = 0; k < NUM_MOTORS; ++k)
      if (x.counts[k] != y.counts[k] || x.applied[k].duty != y.applied[k].duty ||
          x.applied[k].direction != y.applied[k].direction)
        return false;
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s protocol_vectors.json\n", argv[0]);
    return 2;
  }
  std::ifstream in(argv[1]);
  if (!in) {
    std::fprintf(stderr, "cannot open %s\n", argv[1]);
    return 2;
  }
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string text = ss.str();
  const Json root = Parser(text).parse();

  check(root["version"].num == VERSION, "vector file protocol version");

  for (const Json& c : root["crc"].arr) {
    const std::vector<uint8_t> data = unhex(c["data"].str);
    check(crc16(data.data(), data.size()) == c["crc"].num, "crc16 of " + c["data"].str);
  }

  // The table against the bitwise register: every entry (one byte from init 0xFFFF), then
  // pseudo-random buffers; and RFC 1662's good-FCS residue 0xF0B8 over data + FCS (low byte first).
  {
    const uint8_t check_data[] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
    check(crc16(check_data, sizeof check_data) == 0x906E, "crc16 check value 0x906E");
    uint8_t buf[66];
    uint32_t x = 12345;
    bool table_ok = true;
    bool residue_ok = true;
    for (int t = 0; t < 600; ++t) {
      size_t n = 1;
      if (t < 256) {
        buf[0] = static_cast<uint8_t>(t);
      } else {
        x = x * 1103515245u + 12345u;
        n = (x >> 16) % 64;
        for (size_t i = 0; i < n; ++i) {
          x = x * 1103515245u + 12345u;
          buf[i] = static_cast<uint8_t>(x >> 24);
        }
      }
      const uint16_t c = crc16(buf, n);
      table_ok = table_ok && c == static_cast<uint16_t>(crc_register(buf, n) ^ 0xFFFF);
      buf[n] = static_cast<uint8_t>(c);
      buf[n + 1] = static_cast<uint8_t>(c >> 8);
      residue_ok = residue_ok && crc_register(buf, n + 2) == 0xF0B8;
    }
    check(table_ok, "crc16 agrees with the bitwise register");
    check(residue_ok, "crc16 good-FCS residue 0xF0B8");
  }

  for (const Json& c : root["cobs"].arr) {
    const std::vector<uint8_t> raw = unhex(c["raw"].str);
    const std::vector<uint8_t> stuffed = unhex(c["stuffed"].str);
    std::vector<uint8_t> out(raw.size() + raw.size() / 254 + 1);
    const size_t n = cobs_encode(raw.data(), raw.size(), out.data());
    check(hex(out.data(), n) == c["stuffed"].str, "cobs_encode of " + c["raw"].str);
    std::vector<uint8_t> back(stuffed.size() + 1);
    size_t len = 0;
    const Error e = cobs_decode(stuffed.data(), stuffed.size(), back.data(), back.size(), &len);
    check(e == ERR_NONE && hex(back.data(), len) == c["raw"].str,
          "cobs_decode of " + c["stuffed"].str);
  }

  for (const Json& v : root["valid"].arr) {
    const std::string name = v["name"].str;
    const Message expected = message_of(v);
    uint8_t buf[MAX_WIRE_LEN];
    const size_t n = encode(expected, buf, sizeof buf);
    check(hex(buf, n) == v["frame"].str, "encode " + name + ": got " + hex(buf, n));
    const std::vector<uint8_t> frame = unhex(v["frame"].str);
    Message got = Message();
    const Error e = decode(frame.data(), frame.size(), &got);
    check(e == ERR_NONE, "decode " + name + ": " + error_name(e));
    check(e != ERR_NONE || same(got, expected), "decoded fields of " + name);
    check(encode(expected, buf, n - 1) == 0, "encode " + name + " into a short buffer");
  }

  for (const Json& v : root["invalid"].arr) {
    const std::vector<uint8_t> frame = unhex(v["frame"].str);
    Message got = Message();
    const Error e = decode(frame.data(), frame.size(), &got);
    check(v["error"].str == error_name(e),
          "invalid " + v["name"].str + ": expected " + v["error"].str + ", got " + error_name(e));
  }

  const Json& stream = root["stream"];
  const std::vector<uint8_t> bytes = unhex(stream["bytes"].str);
  std::vector<std::string> results;
  FrameReader reader;
  for (uint8_t b : bytes) {
    Message m = Message();
    const FrameReader::Result r = reader.feed(b, &m);
    if (r == FrameReader::MESSAGE) results.push_back("ok:" + std::to_string(m.seq));
    if (r == FrameReader::ERROR) results.push_back(std::string("err:") + error_name(reader.last_error()));
  }
  const std::vector<Json>& want = stream["results"].arr;
  check(results.size() == want.size(), "stream result count " + std::to_string(results.size()) +
                                           " vs " + std::to_string(want.size()));
  for (size_t i = 0; i < results.size() && i < want.size(); ++i)
    check(results[i] == want[i].str, "stream result " + std::to_string(i) + ": " + results[i] +
                                         " vs " + want[i].str);

  std::printf("%d checks, %d failures\n", checks, failures);
  return failures == 0 ? 0 : 1;
}
