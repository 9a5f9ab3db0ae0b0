// Runs the real sketch (firmware/imrac_exo/imrac_exo.ino, included below as C++) against the mock
// Arduino core: pin setup, COMMAND -> PWM/direction pins, quadrature ISRs -> STATUS counts, e-stop
// input, and the watchdog zeroing the pins with no frame arriving. Built and run by
// tests/test_firmware_sketch.py; prints "<n> checks, <m> failures" and exits non-zero on failure.
#include <stdio.h>

#include "Arduino.h"
#include "imrac_exo.ino"

namespace {

using imrac::proto::Message;

int checks = 0;
int failures = 0;

void check(bool ok, const char* what, long got = 0) {
  ++checks;
  if (!ok) {
    ++failures;
    fprintf(stderr, "FAIL: %s (got %ld)\n", what, got);
  }
}

void send(const Message& m) {
  uint8_t buf[imrac::proto::MAX_WIRE_LEN];
  const size_t n = imrac::proto::encode(m, buf, sizeof buf);
  Serial.push_rx(buf, n);
}

void send_command(uint16_t seq, const uint8_t duty[4], const uint8_t dir[4], bool enable) {
  Message m = Message();
  m.type = imrac::proto::MSG_COMMAND;
  m.seq = seq;
  for (int k = 0; k < 4; ++k) {
    m.command.motor[k].duty = duty[k];
    m.command.motor[k].direction = dir[k];
  }
  m.command.flags = enable ? imrac::proto::CMD_FLAG_ENABLE : 0;
  send(m);
}

void send_heartbeat(uint16_t seq) {
  Message m = Message();
  m.type = imrac::proto::MSG_HEARTBEAT;
  m.seq = seq;
  send(m);
}

// The one STATUS the sketch sent since the last call; false if not exactly one valid STATUS.
bool take_status(imrac::proto::Status* out) {
  uint8_t buf[256];
  const size_t n = Serial.take_tx(buf, sizeof buf);
  Message m = Message();
  if (n != imrac::proto::MAX_WIRE_LEN || buf[n - 1] != 0) return false;
  if (imrac::proto::decode(buf, n, &m) != imrac::proto::ERR_NONE) return false;
  if (m.type != imrac::proto::MSG_STATUS) return false;
  *out = m.status;
  return true;
}

// Drive encoder k's channels to state (A << 1 | B), firing the interrupts a real edge would.
void set_encoder(int k, uint8_t state) {
  const uint8_t a = ENC_A_PINS[k];
  const uint8_t b = ENC_B_PINS[k];
  const uint8_t old_a = mock::pin_in[a];
  const uint8_t old_b = mock::pin_in[b];
  mock::pin_in[a] = (state >> 1) & 1;
  mock::pin_in[b] = state & 1;
  mock::interrupts_on = false;
  if (k == 3) {
    if ((old_a != mock::pin_in[a] || old_b != mock::pin_in[b]) && (PCICR & _BV(PCIE2)))
      mock_pcint2_vect();
  } else {
    const int ia = digitalPinToInterrupt(a);
    const int ib = digitalPinToInterrupt(b);
    if (old_a != mock::pin_in[a] && ia >= 0 && mock::isr[ia]) mock::isr[ia]();
    if (old_b != mock::pin_in[b] && ib >= 0 && mock::isr[ib]) mock::isr[ib]();
  }
  mock::interrupts_on = true;
}

void step_encoder(int k, int steps) {  // +1 per forward quadrature step
  static const uint8_t cycle[4] = {0, 1, 3, 2};
  static int pos[4] = {0, 0, 0, 0};
  while (steps != 0) {
    const int d = steps > 0 ? 1 : -1;
    pos[k] = (pos[k] + d + 4) % 4;
    set_encoder(k, cycle[pos[k]]);
    steps -= d;
  }
}

}  // namespace

int main() {
  mock::pin_in[ESTOP_PIN] = 0;  // NC button closed: holds the pin low against the pull-up
  for (int k = 0; k < 4; ++k) {
    mock::pin_in[ENC_A_PINS[k]] = 0;
    mock::pin_in[ENC_B_PINS[k]] = 0;
  }
  setup();
  check(Serial.baud() == 1000000UL, "default baud", static_cast<long>(Serial.baud()));
  check(mock::pin_mode[ESTOP_PIN] == INPUT_PULLUP, "e-stop pin has its pull-up");
  for (int k = 0; k < 4; ++k) {
    check(mock::pin_mode[PWM_PINS[k]] == OUTPUT && mock::pwm[PWM_PINS[k]] == 0,
          "PWM pin output, duty 0");
    check(mock::pin_mode[DIR_PINS[k]] == OUTPUT, "direction pin output");
    check(mock::pin_mode[ENC_A_PINS[k]] == INPUT_PULLUP, "encoder A input");
    check(mock::pin_mode[ENC_B_PINS[k]] == INPUT_PULLUP, "encoder B input");
  }
  for (int i = 0; i < mock::NUM_INTERRUPTS; ++i)
    check(mock::isr[i] != nullptr && mock::isr_mode[i] == CHANGE, "INT handler on CHANGE", i);
  check((PCICR & _BV(PCIE2)) != 0, "PCINT2 enabled");
  check(PCMSK2 == (_BV(PCINT16) | _BV(PCINT17)), "PCMSK2 = A8 | A9", PCMSK2);
  check(TCCR3B == 0x03 && TCCR4B == 0x03, "timers left at the core's PWM frequency");
  check(mock::pin_out[LED_BUILTIN] == HIGH, "fault LED on at boot");

  // A COMMAND drives the pins and is answered by one STATUS.
  mock::now_us = 1000;
  const uint8_t duty[4] = {200, 0, 255, 17};
  const uint8_t dir[4] = {1, 0, 0, 1};
  send_command(7, duty, dir, true);
  loop();
  imrac::proto::Status st;
  check(take_status(&st), "one STATUS for the COMMAND");
  check(st.ack_seq == 7 && st.faults == 0 && st.t_us == 1000, "STATUS header", st.faults);
  for (int k = 0; k < 4; ++k) {
    check(mock::pwm[PWM_PINS[k]] == duty[k], "PWM duty", mock::pwm[PWM_PINS[k]]);
    check(mock::pin_out[DIR_PINS[k]] == (dir[k] ? HIGH : LOW), "direction pin", k);
    check(st.applied[k].duty == duty[k] && st.applied[k].direction == dir[k], "applied", k);
  }
  check(mock::pin_out[LED_BUILTIN] == LOW, "fault LED off");

  // Encoders: the ISRs count x4, with sign, and the STATUS reports the counts.
  step_encoder(0, 10);
  step_encoder(1, -7);
  step_encoder(2, 4096);
  step_encoder(3, -3);
  step_encoder(3, 1);
  mock::now_us = 2000;
  send_heartbeat(8);
  loop();
  check(take_status(&st), "one STATUS for the HEARTBEAT");
  check(st.counts[0] == 10, "encoder 0 count", st.counts[0]);
  check(st.counts[1] == -7, "encoder 1 count", st.counts[1]);
  check(st.counts[2] == 4096, "encoder 2 count", st.counts[2]);
  check(st.counts[3] == -2, "encoder 3 count (PCINT)", st.counts[3]);
  check(mock::interrupts_on, "interrupts back on after reading the counts");

  // E-stop (the NC contact opens: the pull-up takes the pin high) zeroes every PWM pin.
  mock::pin_in[ESTOP_PIN] = 1;
  mock::now_us = 3000;
  send_command(9, duty, dir, true);
  loop();
  check(take_status(&st), "STATUS under e-stop");
  check(st.faults == imrac::proto::FAULT_ESTOP, "ESTOP flag", st.faults);
  for (int k = 0; k < 4; ++k) {
    check(mock::pwm[PWM_PINS[k]] == 0, "PWM zero under e-stop", mock::pwm[PWM_PINS[k]]);
    check(mock::pin_out[DIR_PINS[k]] == LOW, "direction low under e-stop", k);
  }
  check(mock::pin_out[LED_BUILTIN] == HIGH, "fault LED on under e-stop");

  // Released, with the command still fresh: the duty comes back.
  mock::pin_in[ESTOP_PIN] = 0;
  mock::now_us = 4000;
  loop();
  check(mock::pwm[PWM_PINS[0]] == 200, "PWM back after release", mock::pwm[PWM_PINS[0]]);

  // No frame at all: the watchdog alone zeroes the pins 50 ms after the last COMMAND (t = 3 ms).
  mock::now_us = 3000 + 50000;
  loop();
  check(mock::pwm[PWM_PINS[0]] == 200, "PWM still on at exactly the timeout");
  mock::now_us = 3000 + 50001;
  loop();
  for (int k = 0; k < 4; ++k)
    check(mock::pwm[PWM_PINS[k]] == 0, "PWM zero after the watchdog", mock::pwm[PWM_PINS[k]]);
  check(Serial.take_tx(nullptr, 0) == 0, "no STATUS without a host frame");

  printf("%d checks, %d failures\n", checks, failures);
  return failures == 0 ? 0 : 1;
}
