// Runs the real sketch (firmware/imrac_exo/imrac_exo.ino, included below as C++) against the mock
// Arduino core and registers: pin and interrupt setup, UART0 (RX interrupt -> ring -> frames,
// STATUS -> TX ring -> UDRE interrupt), COMMAND -> PWM/direction registers, quadrature ISRs ->
// STATUS counts, e-stop input, and the watchdog zeroing the outputs with no frame arriving. Built
// and run by tests/test_firmware_sketch.py; prints "<n> checks, <m> failures" and exits non-zero
// on failure.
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

// Bytes from the host: into the UART, then its RX interrupt (which drains it while RXC0 is set).
void push_rx(const uint8_t* p, size_t n) {
  for (size_t i = 0; i < n; ++i) mock::rx[mock::rx_len++] = p[i];
  UCSR0A = static_cast<uint8_t>(UCSR0A | _BV(RXC0));
  if (UCSR0B & _BV(RXCIE0)) {
    mock::interrupts_on = false;
    USART0_RX_vect();
    mock::interrupts_on = true;
  }
}

void send(const Message& m) {
  uint8_t buf[imrac::proto::MAX_WIRE_LEN];
  const size_t n = imrac::proto::encode(m, buf, sizeof buf);
  push_rx(buf, n);
}

// What the UDRE interrupt sends while it is enabled, then clears the log.
size_t take_tx(uint8_t* out, size_t cap) {
  for (int guard = 0; (UCSR0B & _BV(UDRIE0)) && guard < 4096; ++guard) USART0_UDRE_vect();
  const size_t n = mock::tx_len < cap ? mock::tx_len : cap;
  for (size_t i = 0; i < n; ++i) out[i] = mock::tx[i];
  mock::tx_len = 0;
  return n;
}

// Duty as the harness reads it from the timer registers (COMnx1 set: OCRnx; else the PORT bit).
int duty_of(int k) {
  switch (k) {
    case 0: return (TCCR3A & _BV(COM3A1)) ? (OCR3A & 0xFF) : ((PORTE & _BV(3)) ? 255 : 0);
    case 1: return (TCCR4A & _BV(COM4A1)) ? (OCR4A & 0xFF) : ((PORTH & _BV(3)) ? 255 : 0);
    case 2: return (TCCR4A & _BV(COM4B1)) ? (OCR4B & 0xFF) : ((PORTH & _BV(4)) ? 255 : 0);
    default: return (TCCR4A & _BV(COM4C1)) ? (OCR4C & 0xFF) : ((PORTH & _BV(5)) ? 255 : 0);
  }
}

int direction_of(int k) { return (PORTA >> k) & 1; }
int led() { return (PORTB >> 7) & 1; }
void set_estop(int level) {
  PINC = static_cast<uint8_t>(level ? (PINC | _BV(7)) : (PINC & ~_BV(7)));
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
  const size_t n = take_tx(buf, sizeof buf);
  Message m = Message();
  if (n != imrac::proto::MAX_WIRE_LEN || buf[n - 1] != 0) return false;
  if (imrac::proto::decode(buf, n, &m) != imrac::proto::ERR_NONE) return false;
  if (m.type != imrac::proto::MSG_STATUS) return false;
  *out = m.status;
  return true;
}

// Encoder k's channel pins: port register, bit of A, bit of B, and the vectors of A and B.
struct EncPins {
  volatile uint8_t* pin;
  uint8_t bit_a, bit_b;
  void (*isr_a)();
  void (*isr_b)();
  uint8_t int_a, int_b;  // EIMSK bits (PCINT2 for encoder 3: checked through PCICR/PCMSK2)
};
const EncPins ENC[4] = {
    {&PINE, 4, 5, mock_int4_vect, mock_int5_vect, INT4, INT5},  // pins 2, 3
    {&PIND, 3, 2, mock_int3_vect, mock_int2_vect, INT3, INT2},  // pins 18, 19
    {&PIND, 1, 0, mock_int1_vect, mock_int0_vect, INT1, INT0},  // pins 20, 21
    {&PINK, 0, 1, mock_pcint2_vect, mock_pcint2_vect, 0, 1},    // A8, A9
};

// Drive encoder k's channels to state (A << 1 | B), firing the interrupts a real edge would.
void set_encoder(int k, uint8_t state) {
  const EncPins& e = ENC[k];
  const uint8_t old = *e.pin;
  uint8_t v = static_cast<uint8_t>(old & ~(_BV(e.bit_a) | _BV(e.bit_b)));
  if (state & 2) v = static_cast<uint8_t>(v | _BV(e.bit_a));
  if (state & 1) v = static_cast<uint8_t>(v | _BV(e.bit_b));
  *e.pin = v;
  const bool a_changed = ((old ^ v) & _BV(e.bit_a)) != 0;
  const bool b_changed = ((old ^ v) & _BV(e.bit_b)) != 0;
  mock::interrupts_on = false;
  if (k == 3) {
    if ((a_changed && (PCMSK2 & _BV(PCINT16))) || (b_changed && (PCMSK2 & _BV(PCINT17)))) {
      if (PCICR & _BV(PCIE2)) mock_pcint2_vect();
    }
  } else {
    if (a_changed && (EIMSK & _BV(e.int_a))) e.isr_a();
    if (b_changed && (EIMSK & _BV(e.int_b))) e.isr_b();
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
  set_estop(0);  // NC button closed: holds the pin low against the pull-up
  PINE = PIND = PINK = 0;
  setup();
  check(UBRR0 == 1 && (UCSR0A & _BV(U2X0)) != 0, "default baud: 1 Mbaud (U2X, UBRR0 = 1)", UBRR0);
  check(UCSR0C == (_BV(UCSZ01) | _BV(UCSZ00)), "8N1", UCSR0C);
  check(UCSR0B == (_BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0)), "RX, TX, RX interrupt on", UCSR0B);
  check(mock::pin_mode[ESTOP_PIN] == INPUT_PULLUP, "e-stop pin has its pull-up");
  for (int k = 0; k < 4; ++k) {
    check(mock::pin_mode[PWM_PINS[k]] == OUTPUT && duty_of(k) == 0, "PWM pin output, duty 0");
    check(mock::pin_mode[DIR_PINS[k]] == OUTPUT && direction_of(k) == 0, "direction pin output");
    check(mock::pin_mode[ENC_A_PINS[k]] == INPUT_PULLUP, "encoder A input");
    check(mock::pin_mode[ENC_B_PINS[k]] == INPUT_PULLUP, "encoder B input");
  }
  // Any edge (ISCn1:0 = 01) on INT0..INT5, all six enabled: encoders 0-2, both channels.
  check(EICRA == 0x55 && EICRB == 0x05, "INT0..INT5 on any edge", (EICRA << 8) | EICRB);
  check(EIMSK == 0x3F, "INT0..INT5 enabled", EIMSK);
  check((PCICR & _BV(PCIE2)) != 0, "PCINT2 enabled");
  check(PCMSK2 == (_BV(PCINT16) | _BV(PCINT17)), "PCMSK2 = A8 | A9", PCMSK2);
  check(TCCR3B == 0x03 && TCCR4B == 0x03, "timers left at the core's PWM frequency");
  check(led() == 1, "fault LED on at boot");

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
    check(duty_of(k) == duty[k], "PWM duty", duty_of(k));
    check(direction_of(k) == dir[k], "direction pin", k);
    check(st.applied[k].duty == duty[k] && st.applied[k].direction == dir[k], "applied", k);
  }
  check(led() == 0, "fault LED off");
  check((UCSR0B & _BV(UDRIE0)) == 0, "UDRE interrupt off once the STATUS is sent");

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
  // More than the ISRs' 16-bit counts hold between two passes of loop() is not needed, but far
  // more in total is: 40,000 steps in passes of 10,000.
  for (int i = 0; i < 4; ++i) {
    step_encoder(1, 10000);
    loop();
  }
  mock::now_us = 2500;
  send_heartbeat(9);
  loop();
  check(take_status(&st) && st.counts[1] == 40000 - 7, "32-bit count past the ISR's 16 bits",
        st.counts[1]);

  // E-stop (the NC contact opens: the pull-up takes the pin high) zeroes every PWM output.
  set_estop(1);
  mock::now_us = 3000;
  send_command(10, duty, dir, true);
  loop();
  check(take_status(&st), "STATUS under e-stop");
  check(st.faults == imrac::proto::FAULT_ESTOP, "ESTOP flag", st.faults);
  for (int k = 0; k < 4; ++k) {
    check(duty_of(k) == 0, "PWM zero under e-stop", duty_of(k));
    check(direction_of(k) == 0, "direction low under e-stop", k);
    check(st.applied[k].duty == 0, "STATUS applied zero under e-stop", k);
  }
  check(led() == 1, "fault LED on under e-stop");

  // Released, with the command still fresh: the duty comes back.
  set_estop(0);
  mock::now_us = 4000;
  loop();
  check(duty_of(0) == 200, "PWM back after release", duty_of(0));

  // No frame at all: the watchdog alone zeroes the pins 50 ms after the last COMMAND (t = 3 ms).
  mock::now_us = 3000 + 50000;
  loop();
  check(duty_of(0) == 200, "PWM still on at exactly the timeout");
  mock::now_us = 3000 + 50001;
  loop();
  for (int k = 0; k < 4; ++k) check(duty_of(k) == 0, "PWM zero after the watchdog", duty_of(k));
  check(led() == 1, "fault LED on after the watchdog");
  uint8_t none[8];
  check(take_tx(none, sizeof none) == 0, "no STATUS without a host frame");

  printf("%d checks, %d failures\n", checks, failures);
  return failures == 0 ? 0 : 1;
}
