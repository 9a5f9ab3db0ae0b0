// Host-side driver for the firmware logic (firmware/imrac_exo/firmware_logic.{h,cpp}).
//
//   g++ -std=c++11 -Wall -Wextra -Werror -Ifirmware/imrac_exo firmware/test_firmware_logic.cpp
//       firmware/imrac_exo/firmware_logic.cpp firmware/imrac_exo/protocol.cpp -o /tmp/fwlogic
//
// tests/test_firmware_sketch.py builds this, feeds it a scenario on stdin and compares what it
// prints with the Python model (src/imrac/hw/firmware_model.py). One command per input line:
//
//   t <us>           set the MCU clock (micros(), mod 2^32) and call update()
//   e <0|1>          e-stop input inactive / active
//   c <n0> .. <n3>   encoder counts reported by the next STATUS frames
//   b <hex>          bytes received from the host; prints "s <hex>" for each STATUS sent
//   a                prints "a <duty0> <dir0> .. <duty3> <dir3>": what the pins drive now
//   f                prints "f <faults>": fault bits a STATUS would carry now
//   q <s0> <s1> ..   quadrature states (A << 1 | B, 0..3); prints "q <sum of quad_delta>"
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "firmware_logic.h"

namespace {

using imrac::proto::NUM_MOTORS;

int hex_digit(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

void print_hex(const uint8_t* p, size_t n) {
  for (size_t i = 0; i < n; ++i) printf("%02x", p[i]);
}

[[noreturn]] void bad_line(const char* line) {
  fprintf(stderr, "bad input line: %s\n", line);
  exit(2);
}

}  // namespace

int main() {
  imrac::fw::FirmwareLogic logic;
  uint32_t now = 0;
  int32_t counts[NUM_MOTORS] = {0, 0, 0, 0};
  static char line[1 << 16];
  while (fgets(line, sizeof line, stdin) != nullptr) {
    const size_t len = strcspn(line, "\r\n");
    line[len] = '\0';
    if (len == 0) continue;
    const char* arg = line + 1;
    switch (line[0]) {
      case 't': {
        char* end = nullptr;
        const unsigned long long t = strtoull(arg, &end, 10);
        if (end == arg) bad_line(line);
        now = static_cast<uint32_t>(t);
        logic.update(now);
        break;
      }
      case 'e':
        logic.set_estop(atoi(arg) != 0);
        break;
      case 'c': {
        long v[NUM_MOTORS];
        if (sscanf(arg, "%ld %ld %ld %ld", &v[0], &v[1], &v[2], &v[3]) != 4) bad_line(line);
        for (uint8_t k = 0; k < NUM_MOTORS; ++k) counts[k] = static_cast<int32_t>(v[k]);
        break;
      }
      case 'b': {
        const char* h = arg;
        while (*h == ' ') ++h;
        const size_t n = strlen(h);
        if (n % 2 != 0) bad_line(line);
        for (size_t i = 0; i < n; i += 2) {
          const int hi = hex_digit(h[i]);
          const int lo = hex_digit(h[i + 1]);
          if (hi < 0 || lo < 0) bad_line(line);
          if (logic.feed(static_cast<uint8_t>(hi * 16 + lo), now)) {
            uint8_t frame[imrac::proto::MAX_WIRE_LEN];
            const size_t m = logic.make_status(now, counts, frame, sizeof frame);
            printf("s ");
            print_hex(frame, m);
            printf("\n");
          }
        }
        break;
      }
      case 'a': {
        imrac::proto::Motor m[NUM_MOTORS];
        logic.applied(now, m);
        printf("a");
        for (uint8_t k = 0; k < NUM_MOTORS; ++k) printf(" %u %u", m[k].duty, m[k].direction);
        printf("\n");
        break;
      }
      case 'f':
        printf("f %u\n", static_cast<unsigned>(logic.faults(now)));
        break;
      case 'q': {
        int sum = 0;
        int prev = -1;
        char* p = line + 1;
        for (;;) {
          char* end = nullptr;
          const long s = strtol(p, &end, 10);
          if (end == p) break;
          if (s < 0 || s > 3) bad_line(line);
          if (prev >= 0)
            sum += imrac::fw::quad_delta(static_cast<uint8_t>(prev), static_cast<uint8_t>(s));
          prev = static_cast<int>(s);
          p = end;
        }
        printf("q %d\n", sum);
        break;
      }
      default:
        bad_line(line);
    }
  }
  return 0;
}
