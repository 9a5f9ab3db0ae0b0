// imrac exoskeleton firmware for the Arduino Mega 2560: 4 DC motors (PWM + direction) and
// 4 quadrature encoders, driven by the host over the wire protocol of docs/protocol.md.
//
// This file is only the hardware layer: pins, encoder interrupts, e-stop input, Serial. All
// behaviour (frame handling, motor watchdog, fault flags, what gets applied) is in
// firmware_logic.{h,cpp}, plain C++ that tests/test_firmware_sketch.py compiles on the host and
// checks against the Python model src/imrac/hw/firmware_model.py.
//
// Build: make -C firmware (Debian's gcc-avr, avr-libc and arduino-core-avr; see firmware/Makefile)
//   gives firmware/build/imrac_exo.elf and .hex, checks their size against the budgets, and
//   builds the simavr harness firmware/build/imrac_simavr that the tests run the ELF in.
// Flash (the Mega's stk500v2 bootloader, over USB):
//   avrdude -p atmega2560 -c wiring -P /dev/ttyACM0 -b 115200 -D -U flash:w:firmware/build/imrac_exo.hex:i
//
// Joints, in protocol order k = 0..3: left hip, left knee, right hip, right knee.
//
// Pin map (Arduino Mega 2560)
// | signal                   | k=0 left hip | k=1 left knee | k=2 right hip | k=3 right knee |
// |--------------------------|--------------|---------------|---------------|----------------|
// | motor PWM (analogWrite)  | 5  (OC3A)    | 6  (OC4A)     | 7  (OC4B)     | 8  (OC4C)      |
// | motor direction          | 22           | 23            | 24            | 25             |
// | encoder channel A        | 2  (INT4)    | 18 (INT3)     | 20 (INT1)     | A8 (PCINT16)   |
// | encoder channel B        | 3  (INT5)    | 19 (INT2)     | 21 (INT0)     | A9 (PCINT17)   |
// | e-stop input             | 30 (INPUT_PULLUP; LOW = run permitted, HIGH = e-stop)         |
// | fault LED                | 13 (LED_BUILTIN; on while WATCHDOG or ESTOP)                  |
// | host link                | 0/1 = Serial (USB), IMRAC_BAUD                                |
//
// Direction pin LOW = positive voltage, HIGH = negative. The six external interrupts (2, 3, 18,
// 19, 20, 21) take encoders 0-2 (attachInterrupt, CHANGE, both channels: x4 decoding). Encoder 3
// uses pin-change interrupt PCINT2 (port K, A8..A15). Pins 18/19 are Serial1 and 20/21 are I2C,
// so neither Serial1 nor Wire can be used. Swap A and B of an encoder to reverse its count.
//
// E-stop: a normally-closed button between pin 30 and GND. Closed (not pressed) pulls the pin
// LOW: run permitted. Pressed, a broken wire or an unplugged connector lets the internal pull-up
// take it HIGH: e-stop, zero duty on every motor and the ESTOP fault bit in every STATUS.
#include <Arduino.h>

// ---- configuration (edit here or pass -D...; before firmware_logic.h, whose fallback is 50 ms)
#ifndef IMRAC_BAUD
#define IMRAC_BAUD 1000000UL  // exact on the Mega's 16 MHz clock (U2X, UBRR = 1)
#endif
#ifndef IMRAC_WATCHDOG_US
#define IMRAC_WATCHDOG_US 50000UL  // no valid COMMAND for this long: zero duty + WATCHDOG
#endif
#ifndef IMRAC_PWM_31KHZ
#define IMRAC_PWM_31KHZ 0  // 1: timers 3 and 4 at prescaler 1 (31.4 kHz PWM); 0: core's 490 Hz
#endif

#include "firmware_logic.h"
#include "protocol.h"

namespace {

using imrac::proto::Motor;
using imrac::proto::NUM_MOTORS;

const uint8_t PWM_PINS[NUM_MOTORS] = {5, 6, 7, 8};
const uint8_t DIR_PINS[NUM_MOTORS] = {22, 23, 24, 25};
const uint8_t ENC_A_PINS[NUM_MOTORS] = {2, 18, 20, A8};
const uint8_t ENC_B_PINS[NUM_MOTORS] = {3, 19, 21, A9};
const uint8_t ESTOP_PIN = 30;
const uint8_t FAULT_LED_PIN = LED_BUILTIN;

imrac::fw::FirmwareLogic g_logic(IMRAC_WATCHDOG_US);

// Encoder state, written by the ISRs. The input-register pointers and masks are set in setup()
// before any interrupt is enabled, so that the ISRs read the ports directly (digitalRead is
// several times slower).
volatile int32_t g_counts[NUM_MOTORS];
volatile uint8_t g_enc_state[NUM_MOTORS];
volatile uint8_t* g_enc_in_a[NUM_MOTORS];
volatile uint8_t* g_enc_in_b[NUM_MOTORS];
uint8_t g_enc_mask_a[NUM_MOTORS];
uint8_t g_enc_mask_b[NUM_MOTORS];

Motor g_out[NUM_MOTORS];  // what the pins are driving now
bool g_led = false;

inline uint8_t encoder_read(uint8_t k) {
  return static_cast<uint8_t>(((*g_enc_in_a[k] & g_enc_mask_a[k]) ? 2u : 0u) |
                              ((*g_enc_in_b[k] & g_enc_mask_b[k]) ? 1u : 0u));
}

// Called from interrupt context only (interrupts are off).
inline void encoder_update(uint8_t k) {
  const uint8_t s = encoder_read(k);
  g_counts[k] += imrac::fw::quad_delta(g_enc_state[k], s);
  g_enc_state[k] = s;
}

void encoder0_isr() { encoder_update(0); }
void encoder1_isr() { encoder_update(1); }
void encoder2_isr() { encoder_update(2); }

// A 32-bit count takes several instructions to read on the 8-bit AVR: read with interrupts off.
void read_counts(int32_t out[NUM_MOTORS]) {
  noInterrupts();
  for (uint8_t k = 0; k < NUM_MOTORS; ++k) out[k] = g_counts[k];
  interrupts();
}

bool estop_active() { return digitalRead(ESTOP_PIN) != LOW; }

void write_motor(uint8_t k, const Motor& m) {
  if (m.direction != g_out[k].direction) {
    analogWrite(PWM_PINS[k], 0);  // never drive the old duty in the new direction
    digitalWrite(DIR_PINS[k], m.direction ? HIGH : LOW);
  }
  analogWrite(PWM_PINS[k], m.duty);
  g_out[k] = m;
}

void apply_outputs(uint32_t now_us) {
  Motor m[NUM_MOTORS];
  g_logic.applied(now_us, m);
  for (uint8_t k = 0; k < NUM_MOTORS; ++k) {
    if (m[k].duty != g_out[k].duty || m[k].direction != g_out[k].direction) write_motor(k, m[k]);
  }
  const bool led =
      (g_logic.faults(now_us) & (imrac::proto::FAULT_WATCHDOG | imrac::proto::FAULT_ESTOP)) != 0;
  if (led != g_led) {
    digitalWrite(FAULT_LED_PIN, led ? HIGH : LOW);
    g_led = led;
  }
}

void send_status(uint32_t now_us) {
  int32_t counts[NUM_MOTORS];
  read_counts(counts);
  uint8_t frame[imrac::proto::MAX_WIRE_LEN];
  const size_t n = g_logic.make_status(now_us, counts, frame, sizeof frame);
  Serial.write(frame, n);
}

}  // namespace

ISR(PCINT2_vect) { encoder_update(3); }  // port K: encoder 3 on A8/A9

void setup() {
  for (uint8_t k = 0; k < NUM_MOTORS; ++k) {
    digitalWrite(PWM_PINS[k], LOW);
    pinMode(PWM_PINS[k], OUTPUT);
    analogWrite(PWM_PINS[k], 0);
    digitalWrite(DIR_PINS[k], LOW);
    pinMode(DIR_PINS[k], OUTPUT);
    g_out[k].duty = 0;
    g_out[k].direction = 0;
  }
#if IMRAC_PWM_31KHZ
  TCCR3B = static_cast<uint8_t>((TCCR3B & 0xF8) | 0x01);  // pin 5
  TCCR4B = static_cast<uint8_t>((TCCR4B & 0xF8) | 0x01);  // pins 6, 7, 8
#endif
  pinMode(FAULT_LED_PIN, OUTPUT);
  digitalWrite(FAULT_LED_PIN, HIGH);  // WATCHDOG until the first COMMAND
  g_led = true;
  pinMode(ESTOP_PIN, INPUT_PULLUP);

  for (uint8_t k = 0; k < NUM_MOTORS; ++k) {
    pinMode(ENC_A_PINS[k], INPUT_PULLUP);
    pinMode(ENC_B_PINS[k], INPUT_PULLUP);
    g_enc_in_a[k] = portInputRegister(digitalPinToPort(ENC_A_PINS[k]));
    g_enc_in_b[k] = portInputRegister(digitalPinToPort(ENC_B_PINS[k]));
    g_enc_mask_a[k] = digitalPinToBitMask(ENC_A_PINS[k]);
    g_enc_mask_b[k] = digitalPinToBitMask(ENC_B_PINS[k]);
    g_counts[k] = 0;
    g_enc_state[k] = encoder_read(k);
  }
  void (*const isrs[3])() = {encoder0_isr, encoder1_isr, encoder2_isr};
  for (uint8_t k = 0; k < 3; ++k) {
    attachInterrupt(digitalPinToInterrupt(ENC_A_PINS[k]), isrs[k], CHANGE);
    attachInterrupt(digitalPinToInterrupt(ENC_B_PINS[k]), isrs[k], CHANGE);
  }
  PCMSK2 |= static_cast<uint8_t>(_BV(PCINT16) | _BV(PCINT17));  // A8, A9
  PCIFR = _BV(PCIF2);  // drop a change latched before now
  PCICR |= _BV(PCIE2);

  Serial.begin(IMRAC_BAUD);
}

void loop() {
  g_logic.set_estop(estop_active());
  uint32_t now = micros();
  g_logic.update(now);
  // At most what is buffered now, so that the outputs below are refreshed on every pass.
  for (int n = Serial.available(); n > 0; --n) {
    const int c = Serial.read();
    if (c < 0) break;
    now = micros();
    if (g_logic.feed(static_cast<uint8_t>(c), now)) send_status(now);
  }
  apply_outputs(now);
}
