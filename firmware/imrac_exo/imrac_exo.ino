// imrac exoskeleton firmware for the Arduino Mega 2560: 4 DC motors (PWM + direction) and
// 4 quadrature encoders, driven by the host over the wire protocol of docs/protocol.md.
//
// This file is only the hardware layer: pins, encoder interrupts, e-stop input, UART0. All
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
// | motor PWM (timers 3, 4)  | 5  (OC3A)    | 6  (OC4A)     | 7  (OC4B)     | 8  (OC4C)      |
// | motor direction          | 22           | 23            | 24            | 25             |
// | encoder channel A        | 2  (INT4)    | 18 (INT3)     | 20 (INT1)     | A8 (PCINT16)   |
// | encoder channel B        | 3  (INT5)    | 19 (INT2)     | 21 (INT0)     | A9 (PCINT17)   |
// | e-stop input             | 30 (INPUT_PULLUP; LOW = run permitted, HIGH = e-stop)         |
// | fault LED                | 13 (LED_BUILTIN; on while WATCHDOG or ESTOP)                  |
// | host link                | 0/1 = UART0 (USB), IMRAC_BAUD, own driver (not Serial)        |
//
// Ports: encoder 0 = PE4/PE5, 1 = PD3/PD2, 2 = PD1/PD0, 3 = PK0/PK1 (A/B); e-stop PC7; direction
// PA0..PA3; PWM OC3A (PE3), OC4A/B/C (PH3/PH4/PH5); LED PB7. The ISRs and outputs use the
// registers directly; pinMode only in setup().
//
// Direction pin LOW = positive voltage, HIGH = negative. The six external interrupts (2, 3, 18,
// 19, 20, 21) take encoders 0-2 (ISR(INTn_vect), any edge, both channels: x4 decoding). Encoder 3
// uses pin-change interrupt PCINT2 (port K, A8..A15). Pins 18/19 are Serial1 and 20/21 are I2C,
// so neither Serial1 nor Wire can be used. Swap A and B of an encoder to reverse its count.
//
// E-stop: a normally-closed button between pin 30 and GND. Closed (not pressed) pulls the pin
// LOW: run permitted. Pressed, a broken wire or an unplugged connector lets the internal pull-up
// take it HIGH: e-stop, zero duty on every motor and the ESTOP fault bit in every STATUS.
//
// Timing (simavr, 16 MHz; benchmarks/bench_firmware.py measures all of it, tests/
// test_firmware_avr.py checks it):
// - One COMMAND/STATUS pair costs ~5,700 CPU cycles including every ISR (RX 17 bytes, UDRE 40
//   bytes, timer 0), 36 % of a 1 kHz period (16,000); the first STATUS byte leaves ~4,000 cycles
//   after the COMMAND's last byte, the outputs are set before it. A COMMAND every 1 ms is answered
//   every time, and so is one per 40 byte times (the most a 1 Mbaud link carries in the STATUS
//   direction: 2.5 kHz on a real 8N1 line). A burst of back-to-back COMMANDs waits in the RX ring
//   (256 B) behind the STATUS frames queued in the TX ring (6 x 40 B): 26 in a row are answered.
// - E-stop -> zero duty: one loop pass (~600 cycles) when idle, < 2,400 cycles while a frame is
//   being handled (the pin is read at the start of every pass, before a frame's decode and after).
// - Encoder ISRs: 48-50 cycles per edge. With the four encoders' edges coinciding (the worst
//   case) the last ISR in priority order (PCINT2) runs ~180 cycles after its edge, so from ~90,000
//   edges/s on it finds its next edge already there: both channels changed, counted as a double
//   step in the direction of the last step (see "encoders" below). The counts stay exact with a
//   COMMAND every 1 ms up to 105,000 edges/s per encoder, x4 steps, all four coinciding (measured;
//   there an ISR often takes two edges at once); three steps between two reads of one encoder's
//   pins would be miscounted. Edges that do not coincide leave more room.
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

// ---- UART0 ------------------------------------------------------------------------------------
// RX: a 256-byte ring with 8-bit indices (they wrap for free); the ISR appends, loop() consumes;
// a byte that finds the ring full is dropped (the frame it belonged to then fails its CRC or
// length check). TX: six 40-byte slots, one STATUS frame each (a STATUS is always exactly
// MAX_WIRE_LEN = 40 bytes on the wire), encoded in place by loop(); the UDRE interrupt sends one
// byte each and turns itself off when the ring is empty. UBRR = F_CPU / (8 * baud) - 1, U2X.
const uint8_t UCSR0B_IDLE = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
const uint8_t UCSR0B_SENDING = UCSR0B_IDLE | _BV(UDRIE0);
const uint8_t TX_SLOT = imrac::proto::MAX_WIRE_LEN;
const uint8_t TX_SIZE = 6 * TX_SLOT;  // 240

// Bytes loop() takes from the RX ring per pass: bounds a pass however much garbage is queued.
const uint8_t RX_BYTES_PER_PASS = 32;

// The ring indices live in the general-purpose I/O registers, which in/out reach in one cycle
// (lds/sts: two): RX head GPIOR0 (written by the RX ISR), TX tail GPIOR1 (UDRE ISR), TX head
// GPIOR2 (loop(), a multiple of TX_SLOT); RX tail in RAM (loop()).
volatile uint8_t g_rx_buf[256];
volatile uint8_t g_tx_buf[TX_SIZE];
#define g_rx_head GPIOR0
volatile uint8_t g_rx_tail;
#define g_tx_head GPIOR2
#define g_tx_tail GPIOR1

void uart_begin() {
  g_rx_head = 0;
  g_tx_head = 0;
  g_tx_tail = 0;
  // U2X before UBRR0, as the Arduino core does: the order does not matter to the MCU, but simavr
  // derives its byte time from U2X when UBRR0 is written (else it runs the line at half rate).
  UCSR0A = _BV(U2X0);
  UBRR0 = static_cast<uint16_t>(F_CPU / (8UL * IMRAC_BAUD) - 1);
  UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);  // 8N1
  UCSR0B = UCSR0B_IDLE;
}

// Room for one more STATUS (head never catches up with tail: head == tail means empty).
inline bool tx_room() {
  const uint8_t h = g_tx_head;
  const uint8_t t = g_tx_tail;
  const uint8_t used = static_cast<uint8_t>(h >= t ? h - t : h + TX_SIZE - t);
  return used < TX_SIZE - TX_SLOT;
}

// The free slot at head, to encode a STATUS into (only when tx_room()). Not the ISR's until
// uart_commit() moves head.
inline uint8_t* tx_slot() { return const_cast<uint8_t*>(g_tx_buf) + g_tx_head; }

// Queue the slot at head and make sure the UDRE interrupt is on.
void uart_commit() {
  uint8_t h = static_cast<uint8_t>(g_tx_head + TX_SLOT);
  if (h == TX_SIZE) h = 0;
  asm volatile("" ::: "memory");  // the slot's bytes are stored before head moves
  // Atomic with the ISR's "ring empty: off": it never runs enabled on an empty ring.
  noInterrupts();
  g_tx_head = h;
  UCSR0B = UCSR0B_SENDING;
  interrupts();
}

// ---- encoders ---------------------------------------------------------------------------------
// The ISRs keep 16-bit counts (cheaper than 32-bit in the ISR); loop() folds them into the 32-bit
// counts on every pass, long before 32,767 edges can accumulate.
//
// A double step (both channels changed since the ISR last read them) is counted as two steps in
// the direction of the last counted step: it means one edge came before the ISR had read the
// pins for the edge before (a pin-change flag is one bit per port, and an INTn flag set twice is
// still one interrupt), which happens when the ISR's latency (a higher-priority encoder ISR, a
// UART ISR running, a cli section) exceeds the edge spacing: e.g. PCINT2, last in priority,
// waits ~180 cycles behind coinciding INT0-5 edges. Counting 0 for it (the textbook decoding)
// loses 2 counts each time; a reversal between two edges that close cannot happen at the speeds
// where it occurs (and a reversal that skips nothing reads as no change either way).
volatile int16_t g_count16[NUM_MOTORS];
// Decoder state per encoder, as a byte offset into QUAD_STEP: dir << 5 | prev << 3, prev = the
// pins (shifted down to bits 1:0) at the last edge, dir = 1 if the last counted step was -1.
// ISR-only after setup().
uint8_t g_enc_state[NUM_MOTORS];
int16_t g_count16_seen[NUM_MOTORS];

constexpr uint8_t quad_state_of(uint8_t dir, uint8_t raw) {
  return static_cast<uint8_t>(dir << 5 | raw << 3);
}
// Position of channel state (A << 1 | B) in the forward sequence 00, 01, 11, 10.
constexpr uint8_t quad_pos(uint8_t s) { return static_cast<uint8_t>(s ^ (s >> 1)); }
// quad_delta's step (+1, -1; 0 for no change), as a constant expression.
constexpr int8_t quad_single(uint8_t prev, uint8_t raw) {
  return static_cast<int8_t>(((quad_pos(raw) - quad_pos(prev)) & 3) == 1   ? 1
                             : ((quad_pos(raw) - quad_pos(prev)) & 3) == 3 ? -1
                                                                           : 0);
}
// Step of an edge: the x4 step, negated for B:A pin order; a double step (prev ^ raw == 3) counts
// 2 in the direction of the last counted step (dir: 1 if it was -1, in the count's sense).
constexpr int8_t quad_step(uint8_t dir, uint8_t prev, uint8_t raw, bool swapped) {
  return (prev ^ raw) == 3 ? static_cast<int8_t>(dir ? -2 : 2)
                           : static_cast<int8_t>(swapped ? -quad_single(prev, raw)
                                                         : quad_single(prev, raw));
}
constexpr uint8_t quad_next(uint8_t dir, uint8_t prev, uint8_t raw, bool swapped) {
  return quad_state_of(quad_step(dir, prev, raw, swapped) > 0   ? 0
                       : quad_step(dir, prev, raw, swapped) < 0 ? 1
                                                                : dir,
                       raw);
}
// QUAD_STEP[state + 2 * raw] = {-step, next state}, state = quad_state_of(dir, prev): 64 bytes
// per pin order (QUAD_STEP_SWAPPED: B in bit 1, encoders 0 and 3). In RAM, for the asm ISRs' ld;
// the step negated for their branch-free 16-bit subtract (sub, sbci 0, +1 to the high byte when
// the subtrahend is negative).
#define IMRAC_Q(d, p, r, sw) \
  static_cast<int8_t>(-quad_step(d, p, r, sw)), static_cast<int8_t>(quad_next(d, p, r, sw))
#define IMRAC_Q4(d, p, sw) IMRAC_Q(d, p, 0, sw), IMRAC_Q(d, p, 1, sw), IMRAC_Q(d, p, 2, sw), \
                           IMRAC_Q(d, p, 3, sw)
#define IMRAC_Q16(d, sw) IMRAC_Q4(d, 0, sw), IMRAC_Q4(d, 1, sw), IMRAC_Q4(d, 2, sw), \
                         IMRAC_Q4(d, 3, sw)
extern const int8_t QUAD_STEP[64] = {IMRAC_Q16(0, false), IMRAC_Q16(1, false)};
extern const int8_t QUAD_STEP_SWAPPED[64] = {IMRAC_Q16(0, true), IMRAC_Q16(1, true)};
#undef IMRAC_Q16
#undef IMRAC_Q4
#undef IMRAC_Q
int32_t g_counts[NUM_MOTORS];

// One edge of encoder k: `raw` = its two pins as they sit in the port, shifted down to bits 1:0.
// Encoders 1 and 2 have A in bit 1 (raw = A << 1 | B, quad_delta's order); 0 and 3 have B in bit
// 1, which runs quad_delta's sequence backwards: `swapped` negates the step. What the asm ISRs do.
inline __attribute__((always_inline)) void encoder_edge(uint8_t k, uint8_t raw, bool swapped) {
  const int8_t* e = (swapped ? QUAD_STEP_SWAPPED : QUAD_STEP) + g_enc_state[k] + 2 * raw;
  g_enc_state[k] = static_cast<uint8_t>(e[1]);
  g_count16[k] = static_cast<int16_t>(g_count16[k] - e[0]);
}

inline __attribute__((always_inline)) uint8_t encoder_raw(uint8_t k) {
  switch (k) {
    case 0: return static_cast<uint8_t>((PINE >> 4) & 3u);  // PE5 = B, PE4 = A
    case 1: return static_cast<uint8_t>((PIND >> 2) & 3u);  // PD3 = A, PD2 = B
    case 2: return static_cast<uint8_t>(PIND & 3u);         // PD1 = A, PD0 = B
    default: return static_cast<uint8_t>(PINK & 3u);        // PK1 = B, PK0 = A
  }
}

void fold_counts() {
  for (uint8_t k = 0; k < NUM_MOTORS; ++k) {
    noInterrupts();
    const int16_t c = g_count16[k];
    interrupts();
    const int16_t d = static_cast<int16_t>(c - g_count16_seen[k]);
    if (d != 0) {
      g_counts[k] += d;
      g_count16_seen[k] = c;
    }
  }
}

// ---- outputs ----------------------------------------------------------------------------------

inline bool estop_active() { return (PINC & _BV(7)) != 0; }  // pin 30; HIGH = e-stop

// What analogWrite does for pins 5..8 (0 and 255: plain output, LOW or HIGH; else COMnx1 set and
// the duty in OCRnx), without its pinMode and pin lookups: from a table of the registers.
struct PwmRegs {
  volatile uint8_t* tccr;  // TCCRnA
  uint8_t com;             // its COMnx1 bit
  volatile uint16_t* ocr;  // OCRnx
  volatile uint8_t* port;  // the pin as a plain output
  uint8_t pin;
};
const PwmRegs PWM_REGS[NUM_MOTORS] = {
    {&TCCR3A, _BV(COM3A1), &OCR3A, &PORTE, _BV(3)},  // pin 5
    {&TCCR4A, _BV(COM4A1), &OCR4A, &PORTH, _BV(3)},  // pin 6
    {&TCCR4A, _BV(COM4B1), &OCR4B, &PORTH, _BV(4)},  // pin 7
    {&TCCR4A, _BV(COM4C1), &OCR4C, &PORTH, _BV(5)},  // pin 8
};

void pwm_write(uint8_t k, uint8_t duty) {
  const PwmRegs& r = PWM_REGS[k];
  if (duty != 0 && duty != 255) {
    *r.ocr = duty;
    *r.tccr = static_cast<uint8_t>(*r.tccr | r.com);
  } else {
    *r.tccr = static_cast<uint8_t>(*r.tccr & ~r.com);
    *r.port = static_cast<uint8_t>(duty ? (*r.port | r.pin) : (*r.port & ~r.pin));
  }
}

Motor g_out[NUM_MOTORS];  // what the pins are driving now
bool g_led = false;

// E-stop fast path, before anything else in a pass: every PWM output off (plain output, LOW) in
// a few instructions; refresh() then sets the direction pins, LED and state as usual.
inline void estop_kill() {
  TCCR3A &= static_cast<uint8_t>(~_BV(COM3A1));
  TCCR4A &= static_cast<uint8_t>(~(_BV(COM4A1) | _BV(COM4B1) | _BV(COM4C1)));
  PORTE &= static_cast<uint8_t>(~_BV(3));
  PORTH &= static_cast<uint8_t>(~(_BV(3) | _BV(4) | _BV(5)));
  for (uint8_t k = 0; k < NUM_MOTORS; ++k) g_out[k].duty = 0;
}

void write_motor(uint8_t k, const Motor& m) {
  if (m.direction != g_out[k].direction) {
    pwm_write(k, 0);  // never drive the old duty in the new direction
    if (m.direction) PORTA |= static_cast<uint8_t>(1u << k);
    else PORTA &= static_cast<uint8_t>(~(1u << k));
  }
  pwm_write(k, m.duty);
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
    if (led) PORTB |= _BV(7); else PORTB &= static_cast<uint8_t>(~_BV(7));
    g_led = led;
  }
}

void refresh(bool estop, uint32_t now_us) {
  g_logic.set_estop(estop);
  g_logic.update(now_us);
  apply_outputs(now_us);
  fold_counts();
}

// Right after refresh() (g_counts is current), with tx_room().
void send_status(uint32_t now_us) {
  if (g_logic.make_status(now_us, g_counts, tx_slot(), TX_SLOT) == TX_SLOT) uart_commit();
}

}  // namespace

// ---- interrupts (each vector its own handler: no attachInterrupt dispatch) -------------------
#if defined(__AVR__)
// Hand-written: gcc 5.4's ISR prologue alone (r0, r1, SREG, RAMPZ and every scratch register it
// touches) costs more than the whole edge. This one saves three registers, reads the port first
// (the window for a second edge of the same encoder to slip in unseen is the few cycles from the
// interrupt to that read), looks the step and the next decoder state up in QUAD_STEP (at the
// state + 2 * raw: a double step counts 2 in the last direction) and subtracts the negated step
// from the 16-bit count without a branch (sub, sbci 0, sbrc/inc; no use of r1, which is not
// guaranteed 0 mid-instruction sequence in the interrupted code). Cycles per edge, vector entry
// to reti, measured in simavr: 48-50 (the Arduino attachInterrupt/PCINT handlers took 206-212).
#define IMRAC_ENCODER_ISR(vect, read_pin, pin_addr, to_raw, k)                       \
  ISR(vect, ISR_NAKED) {                                                             \
    asm volatile(                                                                    \
        "push r24\n\t" read_pin "\n\t"                                            \
        "push r30\n\t"                                                              \
        "in r30, __SREG__\n\t"                                                      \
        "push r30\n\t"                                                              \
        "push r31\n\t" to_raw                                                       \
        "lsl r24\n\t"                                                               \
        "lds r30, %[st]\n\t"                                                        \
        "or r30, r24\n\t"                                                           \
        "ldi r31, 0\n\t"                                                            \
        "subi r30, lo8(-(%[tbl]))\n\t"                                              \
        "sbci r31, hi8(-(%[tbl]))\n\t"                                              \
        "ld r24, Z+\n\t"                                                            \
        "ld r30, Z\n\t"                                                             \
        "sts %[st], r30\n\t"                                                        \
        "lds r30, %[cnt]\n\t"                                                       \
        "lds r31, %[cnt]+1\n\t"                                                     \
        "sub r30, r24\n\t"                                                          \
        "sbci r31, 0\n\t"                                                           \
        "sbrc r24, 7\n\t"                                                           \
        "inc r31\n\t"                                                               \
        "sts %[cnt]+1, r31\n\t"                                                     \
        "sts %[cnt], r30\n\t"                                                       \
        "pop r31\n\t"                                                               \
        "pop r30\n\t"                                                               \
        "out __SREG__, r30\n\t"                                                     \
        "pop r30\n\t"                                                               \
        "pop r24\n\t"                                                               \
        "reti\n\t" ::[st] "i"(&g_enc_state[k]),                                     \
        [cnt] "i"(&g_count16[k]),                                                   \
        [tbl] "i"(k == 0 || k == 3 ? QUAD_STEP_SWAPPED : QUAD_STEP), [pin] "n"(pin_addr)); \
  }
#define IMRAC_IN "in r24, %[pin]"
#define IMRAC_LDS "lds r24, %[pin]"
#define IMRAC_RAW_E "swap r24\n\tandi r24, 3\n\t"  // PE5:PE4 = B:A
#define IMRAC_RAW_D32 "lsr r24\n\tlsr r24\n\tandi r24, 3\n\t"  // PD3:PD2 = A:B
#define IMRAC_RAW_10 "andi r24, 3\n\t"  // PD1:PD0 = A:B, PK1:PK0 = B:A
IMRAC_ENCODER_ISR(INT4_vect, IMRAC_IN, _SFR_IO_ADDR(PINE), IMRAC_RAW_E, 0)    // pin 2
IMRAC_ENCODER_ISR(INT5_vect, IMRAC_IN, _SFR_IO_ADDR(PINE), IMRAC_RAW_E, 0)    // pin 3
IMRAC_ENCODER_ISR(INT3_vect, IMRAC_IN, _SFR_IO_ADDR(PIND), IMRAC_RAW_D32, 1)  // pin 18
IMRAC_ENCODER_ISR(INT2_vect, IMRAC_IN, _SFR_IO_ADDR(PIND), IMRAC_RAW_D32, 1)  // pin 19
IMRAC_ENCODER_ISR(INT1_vect, IMRAC_IN, _SFR_IO_ADDR(PIND), IMRAC_RAW_10, 2)   // pin 20
IMRAC_ENCODER_ISR(INT0_vect, IMRAC_IN, _SFR_IO_ADDR(PIND), IMRAC_RAW_10, 2)   // pin 21
IMRAC_ENCODER_ISR(PCINT2_vect, IMRAC_LDS, _SFR_MEM_ADDR(PINK), IMRAC_RAW_10, 3)  // A8, A9
#else
// The host build (tests/arduino_mock): the same decoding in C.
ISR(INT4_vect) { encoder_edge(0, encoder_raw(0), true); }   // pin 2
ISR(INT5_vect) { encoder_edge(0, encoder_raw(0), true); }   // pin 3
ISR(INT3_vect) { encoder_edge(1, encoder_raw(1), false); }  // pin 18
ISR(INT2_vect) { encoder_edge(1, encoder_raw(1), false); }  // pin 19
ISR(INT1_vect) { encoder_edge(2, encoder_raw(2), false); }  // pin 20
ISR(INT0_vect) { encoder_edge(2, encoder_raw(2), false); }  // pin 21
ISR(PCINT2_vect) { encoder_edge(3, encoder_raw(3), true); }  // port K: A8, A9
#endif

#if defined(__AVR__)
// Both UART ISRs by hand, for the same reason as the encoders': gcc's prologue/epilogue would be
// most of their cost. RX drains the UART while RXC0 is set (its two-byte FIFO; simavr also
// delivers bytes in pairs when the host streams). Cycles, vector entry to reti, measured in
// simavr: RX 62-64 for the usual two bytes; UDRE 35-37 per byte.
ISR(USART0_RX_vect, ISR_NAKED) {
  asm volatile(
      "push r24\n\t"
      "in r24, __SREG__\n\t"
      "push r24\n\t"
      "push r25\n\t"
      "push r30\n\t"
      "push r31\n"
      "1:\tlds r24, %[udr]\n\t"  // read even when dropped: clears RXC0
      "in r30, %[head]\n\t"
      "mov r25, r30\n\t"
      "inc r25\n\t"
      "lds r31, %[tail]\n\t"
      "cp r25, r31\n\t"
      "breq 2f\n\t"  // head + 1 == tail: ring full, drop
      "ldi r31, 0\n\t"
      "subi r30, lo8(-(%[buf]))\n\t"
      "sbci r31, hi8(-(%[buf]))\n\t"
      "st Z, r24\n\t"
      "out %[head], r25\n"
      "2:\tlds r24, %[ucsra]\n\t"
      "sbrc r24, %[rxc]\n\t"
      "rjmp 1b\n\t"
      "pop r31\n\t"
      "pop r30\n\t"
      "pop r25\n\t"
      "pop r24\n\t"
      "out __SREG__, r24\n\t"
      "pop r24\n\t"
      "reti\n\t" ::[udr] "n"(_SFR_MEM_ADDR(UDR0)),
      [ucsra] "n"(_SFR_MEM_ADDR(UCSR0A)), [rxc] "n"(RXC0), [head] "I"(_SFR_IO_ADDR(GPIOR0)),
      [tail] "i"(&g_rx_tail), [buf] "i"(g_rx_buf));
}

ISR(USART0_UDRE_vect, ISR_NAKED) {
  asm volatile(
      "push r30\n\t"
      "in r30, __SREG__\n\t"
      "push r30\n\t"
      "push r31\n\t"
      "in r30, %[tail]\n\t"
      "ldi r31, 0\n\t"
      "subi r30, lo8(-(%[buf]))\n\t"
      "sbci r31, hi8(-(%[buf]))\n\t"
      "ld r31, Z\n\t"
      "sts %[udr], r31\n\t"
      "in r30, %[tail]\n\t"
      "inc r30\n\t"
      "cpi r30, %[size]\n\t"
      "brne 1f\n\t"
      "ldi r30, 0\n"
      "1:\tout %[tail], r30\n\t"
      "in r31, %[head]\n\t"
      "cp r30, r31\n\t"
      "brne 2f\n\t"
      "ldi r31, %[idle]\n\t"  // ring empty: UDRE interrupt off
      "sts %[ucsrb], r31\n"
      "2:\tpop r31\n\t"
      "pop r30\n\t"
      "out __SREG__, r30\n\t"
      "pop r30\n\t"
      "reti\n\t" ::[udr] "n"(_SFR_MEM_ADDR(UDR0)),
      [ucsrb] "n"(_SFR_MEM_ADDR(UCSR0B)), [idle] "n"(UCSR0B_IDLE), [size] "n"(TX_SIZE),
      [head] "I"(_SFR_IO_ADDR(GPIOR2)), [tail] "I"(_SFR_IO_ADDR(GPIOR1)), [buf] "i"(g_tx_buf));
}
#else
ISR(USART0_RX_vect) {
  uint8_t h = g_rx_head;
  do {
    const uint8_t c = UDR0;
    const uint8_t n = static_cast<uint8_t>(h + 1);
    if (n != g_rx_tail) {
      g_rx_buf[h] = c;
      h = n;
    }
  } while (UCSR0A & _BV(RXC0));
  g_rx_head = h;
}

ISR(USART0_UDRE_vect) {
  uint8_t t = g_tx_tail;
  UDR0 = g_tx_buf[t];
  if (++t == TX_SIZE) t = 0;
  g_tx_tail = t;
  if (t == g_tx_head) UCSR0B = UCSR0B_IDLE;
}
#endif

void setup() {
  for (uint8_t k = 0; k < NUM_MOTORS; ++k) {
    pwm_write(k, 0);
    pinMode(PWM_PINS[k], OUTPUT);
    pinMode(DIR_PINS[k], OUTPUT);
    g_out[k].duty = 0;
    g_out[k].direction = 0;
  }
  PORTA &= 0xF0;  // direction pins LOW
#if IMRAC_PWM_31KHZ
  TCCR3B = static_cast<uint8_t>((TCCR3B & 0xF8) | 0x01);  // pin 5
  TCCR4B = static_cast<uint8_t>((TCCR4B & 0xF8) | 0x01);  // pins 6, 7, 8
#endif
  pinMode(FAULT_LED_PIN, OUTPUT);
  PORTB |= _BV(7);  // fault LED: WATCHDOG until the first COMMAND
  g_led = true;
  pinMode(ESTOP_PIN, INPUT_PULLUP);

  for (uint8_t k = 0; k < NUM_MOTORS; ++k) {
    pinMode(ENC_A_PINS[k], INPUT_PULLUP);
    pinMode(ENC_B_PINS[k], INPUT_PULLUP);
  }
  for (uint8_t k = 0; k < NUM_MOTORS; ++k) {
    g_enc_state[k] = quad_state_of(0, encoder_raw(k));
    g_count16[k] = 0;
    g_count16_seen[k] = 0;
    g_counts[k] = 0;
  }
  // INT0..INT5 on any edge (ISCn1:0 = 01), flags of earlier changes dropped, then enabled.
  EICRA = _BV(ISC30) | _BV(ISC20) | _BV(ISC10) | _BV(ISC00);
  EICRB = _BV(ISC50) | _BV(ISC40);
  const uint8_t ints = _BV(INT0) | _BV(INT1) | _BV(INT2) | _BV(INT3) | _BV(INT4) | _BV(INT5);
  EIFR = ints;
  EIMSK |= ints;
  PCMSK2 |= static_cast<uint8_t>(_BV(PCINT16) | _BV(PCINT17));  // A8, A9
  PCIFR = _BV(PCIF2);  // drop a change latched before now
  PCICR |= _BV(PCIE2);

  uart_begin();
}

void loop() {
#if defined(__AVR__)
  // A symbol at the start of each pass, for cycle accounting in simavr (--count-pc; see
  // benchmarks/bench_firmware.py). Costs nothing: it is only a label.
  asm volatile(".global imrac_loop_pass\nimrac_loop_pass:");
#endif
  // Every pass: the received bytes (up to the end of one valid frame, at most RX_BYTES_PER_PASS;
  // a delimiter waits in the RX ring until the TX ring has room for its STATUS), then e-stop pin,
  // clock, watchdog, outputs and counts (refresh(), a few hundred cycles), then that frame's
  // STATUS. So a new COMMAND, an e-stop and a watchdog expiry drive the pins before the STATUS
  // that reports them is sent. The e-stop pin is also looked at first thing in a pass and before
  // a frame is decoded (estop_kill(): PWM off in a few instructions), so e-stop -> zero duty
  // takes at most one pass, or the handling of one frame.
  if (estop_active()) estop_kill();
  const uint32_t now = micros();
  bool frame = false;
  uint8_t t = g_rx_tail;
  const uint8_t h = g_rx_head;
  asm volatile("" ::: "memory");  // the bytes before head are read after head
  const uint8_t* const rx = const_cast<const uint8_t*>(g_rx_buf);
  for (uint8_t budget = RX_BYTES_PER_PASS; t != h && budget != 0; --budget) {
    const uint8_t c = rx[t];
    if (c == 0) {
      if (!tx_room()) break;
      if (estop_active()) estop_kill();  // before the frame's decode, encode and send
    }
    ++t;
    if (g_logic.feed(c, now)) {
      frame = true;
      break;
    }
  }
  g_rx_tail = t;  // the ISR sees the room once per pass
  const bool estop = estop_active();
  if (estop) estop_kill();  // after a frame's decode, before its encode
  refresh(estop, now);
  if (frame) send_status(now);
}
