// State and functions of the mock Arduino core (see Arduino.h next to this file).
#include "Arduino.h"

#include <string.h>

namespace mock {
uint8_t pin_mode[NUM_PINS];
uint8_t pin_out[NUM_PINS];
int pwm[NUM_PINS];
volatile uint8_t pin_in[NUM_PINS];
void (*isr[NUM_INTERRUPTS])();
int isr_mode[NUM_INTERRUPTS];
uint32_t now_us = 0;
bool interrupts_on = true;

struct Init {
  Init() {
    for (int p = 0; p < NUM_PINS; ++p) pwm[p] = -1;
  }
} init;
}  // namespace mock

volatile uint8_t PCICR = 0;
volatile uint8_t PCIFR = 0;
volatile uint8_t PCMSK2 = 0;
volatile uint8_t TCCR3B = 0x03;  // the core's prescaler 64
volatile uint8_t TCCR4B = 0x03;
MockSerial Serial;

void pinMode(uint8_t pin, uint8_t mode) { mock::pin_mode[pin] = mode; }  // levels: pin_in
void digitalWrite(uint8_t pin, uint8_t value) { mock::pin_out[pin] = value ? HIGH : LOW; }
int digitalRead(uint8_t pin) { return mock::pin_in[pin] ? HIGH : LOW; }
void analogWrite(uint8_t pin, int value) { mock::pwm[pin] = value; }

int digitalPinToInterrupt(uint8_t pin) {  // the Mega 2560 core's numbering
  switch (pin) {
    case 2: return 0;
    case 3: return 1;
    case 21: return 2;
    case 20: return 3;
    case 19: return 4;
    case 18: return 5;
    default: return NOT_AN_INTERRUPT;
  }
}

void attachInterrupt(uint8_t interrupt, void (*handler)(), int mode) {
  if (interrupt < mock::NUM_INTERRUPTS) {
    mock::isr[interrupt] = handler;
    mock::isr_mode[interrupt] = mode;
  }
}

unsigned long micros() { return mock::now_us; }
unsigned long millis() { return mock::now_us / 1000; }
void noInterrupts() { mock::interrupts_on = false; }
void interrupts() { mock::interrupts_on = true; }

size_t MockSerial::write(uint8_t b) { return write(&b, 1); }

size_t MockSerial::write(const uint8_t* p, size_t n) {
  if (n > CAP - tx_len_) n = CAP - tx_len_;
  memcpy(tx_ + tx_len_, p, n);
  tx_len_ += n;
  return n;
}

void MockSerial::push_rx(const uint8_t* p, size_t n) {
  if (rx_pos_ == rx_len_) rx_pos_ = rx_len_ = 0;
  if (n > CAP - rx_len_) n = CAP - rx_len_;
  memcpy(rx_ + rx_len_, p, n);
  rx_len_ += n;
}

size_t MockSerial::take_tx(uint8_t* out, size_t cap) {
  const size_t n = tx_len_ < cap ? tx_len_ : cap;
  memcpy(out, tx_, n);
  tx_len_ = 0;
  return n;
}
