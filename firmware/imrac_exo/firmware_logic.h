// The exoskeleton firmware's logic, without the hardware: frame handling, motor watchdog, fault
// flags, and the duty/direction that gets applied.
//
// Plain C++11 (no Arduino headers, no STL, no heap, no exceptions), so that the same code builds
// with avr-g++ inside the sketch and with g++ on the host, where tests/test_firmware_sketch.py
// checks it against the Python model src/imrac/hw/firmware_model.py. imrac_exo.ino is only the
// hardware layer around it (pins, interrupts, UART0). Behaviour: docs/protocol.md.
//
// Time is the MCU clock in microseconds (micros()); it wraps every 2^32 us and all comparisons
// are done on unsigned differences, so the wrap is harmless.
#ifndef IMRAC_FIRMWARE_LOGIC_H
#define IMRAC_FIRMWARE_LOGIC_H

#include <stddef.h>
#include <stdint.h>

#include "protocol.h"

// Longest time without a valid COMMAND before the outputs are forced to zero, in us.
#ifndef IMRAC_WATCHDOG_US
#define IMRAC_WATCHDOG_US 50000UL
#endif

namespace imrac {
namespace fw {

// Quadrature (x4) decoding: change of count when the channel state (A << 1 | B) goes from
// `prev` to `curr`. The forward sequence is 00 -> 01 -> 11 -> 10 -> 00 (+1 per step). No change
// and an impossible jump (both channels changed, i.e. a missed edge) give 0.
inline int8_t quad_delta(uint8_t prev, uint8_t curr) {
  static const int8_t table[16] = {0, 1, -1, 0, -1, 0, 0, 1, 1, 0, 0, -1, 0, -1, 1, 0};
  return table[((prev & 3u) << 2) | (curr & 3u)];
}

class FirmwareLogic {
 public:
  explicit FirmwareLogic(uint32_t watchdog_us = IMRAC_WATCHDOG_US);

  // Advance the clock to now_us. Latches watchdog expiry, so that a later wrap of the 32-bit
  // clock cannot make a stale command look fresh again. Call it on every loop pass (at the very
  // least once per 71 minutes); feed() calls it too.
  void update(uint32_t now_us);

  // State of the e-stop input (true = e-stop active).
  void set_estop(bool active) { estop_ = active; }

  // Feed one byte received from the host at now_us. Returns true when the byte completed a valid
  // host frame (COMMAND or HEARTBEAT): the caller must then send make_status() for it, so that
  // the host gets exactly one STATUS per valid frame. Bad frames (and a STATUS sent to the MCU)
  // only set BAD_CRC / BAD_FRAME for the next STATUS.
  bool feed(uint8_t byte, uint32_t now_us);

  // Encode the STATUS for the frame feed() just accepted (at the same now_us: feed() did the
  // update()) into out[cap] (cap >= MAX_WIRE_LEN), including the trailing 0x00, with the given
  // encoder counts. Clears the reported BAD_CRC /
  // BAD_FRAME flags and advances the STATUS sequence number. Returns the frame length.
  size_t make_status(uint32_t now_us, const int32_t counts[proto::NUM_MOTORS], uint8_t* out,
                     size_t cap);

  // Fault bits a STATUS sent at now_us would carry (WATCHDOG, ESTOP, pending BAD_CRC/BAD_FRAME).
  uint16_t faults(uint32_t now_us) const;

  // Duty/direction to drive at now_us: the last COMMAND's, or zero under WATCHDOG or ESTOP or
  // when that COMMAND had enable = 0.
  void applied(uint32_t now_us, proto::Motor out[proto::NUM_MOTORS]) const;

  uint32_t watchdog_us() const { return watchdog_us_; }

 private:
  bool watchdog_expired(uint32_t now_us) const;

  proto::FrameReader reader_;
  proto::Command command_;  // the last valid COMMAND
  uint32_t watchdog_us_;
  uint32_t last_command_us_;
  bool fresh_;  // a valid COMMAND arrived and the watchdog has not expired since
  bool estop_;
  uint16_t pending_;  // BAD_CRC / BAD_FRAME since the last STATUS
  uint16_t ack_seq_;  // seq of the last valid host frame
  uint16_t status_seq_;
};

}  // namespace fw
}  // namespace imrac

#endif  // IMRAC_FIRMWARE_LOGIC_H
