// The exoskeleton firmware's logic; see firmware_logic.h and docs/protocol.md.
#include "firmware_logic.h"

namespace imrac {
namespace fw {

using proto::Message;
using proto::NUM_MOTORS;

FirmwareLogic::FirmwareLogic(uint32_t watchdog_us)
    : reader_(),
      command_(),
      watchdog_us_(watchdog_us),
      last_command_us_(0),
      fresh_(false),
      estop_(false),
      pending_(0),
      ack_seq_(0),
      status_seq_(0) {}

bool FirmwareLogic::watchdog_expired(uint32_t now_us) const {
  return !fresh_ || static_cast<uint32_t>(now_us - last_command_us_) > watchdog_us_;
}

void FirmwareLogic::update(uint32_t now_us) {
  if (watchdog_expired(now_us)) fresh_ = false;
}

bool FirmwareLogic::feed(uint8_t byte, uint32_t now_us) {
  Message msg;
  const proto::FrameReader::Result r = reader_.feed(byte, &msg);
  if (r == proto::FrameReader::PENDING) return false;
  update(now_us);  // only here: a byte that completes nothing changes nothing
  if (r == proto::FrameReader::ERROR) {
    pending_ |= reader_.last_error() == proto::ERR_CRC ? proto::FAULT_BAD_CRC
                                                       : proto::FAULT_BAD_FRAME;
    return false;
  }
  if (msg.type == proto::MSG_COMMAND) {
    command_ = msg.command;
    last_command_us_ = now_us;
    fresh_ = true;
  } else if (msg.type != proto::MSG_HEARTBEAT) {
    pending_ |= proto::FAULT_BAD_FRAME;  // a STATUS sent to the MCU
    return false;
  }
  ack_seq_ = msg.seq;
  return true;
}

uint16_t FirmwareLogic::faults(uint32_t now_us) const {
  uint16_t f = pending_;
  if (watchdog_expired(now_us)) f |= proto::FAULT_WATCHDOG;
  if (estop_) f |= proto::FAULT_ESTOP;
  return f;
}

void FirmwareLogic::applied(uint32_t now_us, proto::Motor out[NUM_MOTORS]) const {
  const bool drive = !watchdog_expired(now_us) && !estop_ &&
                     (command_.flags & proto::CMD_FLAG_ENABLE) != 0;
  if (drive) {
    for (uint8_t k = 0; k < NUM_MOTORS; ++k) out[k] = command_.motor[k];
  } else {
    for (uint8_t k = 0; k < NUM_MOTORS; ++k) out[k] = proto::Motor();
  }
}

size_t FirmwareLogic::make_status(uint32_t now_us, const int32_t counts[NUM_MOTORS],
                                  uint8_t* out, size_t cap) {
  proto::Motor m[NUM_MOTORS];
  applied(now_us, m);
  const size_t n =
      proto::encode_status(status_seq_, now_us, ack_seq_, faults(now_us), counts, m, out, cap);
  if (n == 0) return 0;  // out too small: nothing sent, nothing cleared
  pending_ = 0;
  status_seq_ = static_cast<uint16_t>(status_seq_ + 1);
  return n;
}

}  // namespace fw
}  // namespace imrac
