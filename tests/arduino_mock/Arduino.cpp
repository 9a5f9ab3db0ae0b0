// State and functions of the mock Arduino core (see Arduino.h next to this file).
#include "Arduino.h"

volatile uint8_t PINC, PIND, PINE, PINK;
volatile uint8_t PORTA, PORTB, PORTE, PORTH;
volatile uint8_t TCCR3A = 0x01;  // the core's init(): 8-bit phase-correct PWM, prescaler 64
volatile uint8_t TCCR3B = 0x03;
volatile uint8_t TCCR4A = 0x01;
volatile uint8_t TCCR4B = 0x03;
volatile uint16_t OCR3A, OCR4A, OCR4B, OCR4C;
volatile uint8_t EICRA, EICRB, EIMSK, EIFR;
volatile uint8_t PCICR, PCIFR, PCMSK2;
volatile uint8_t UCSR0A = _BV(UDRE0);
volatile uint8_t UCSR0B, UCSR0C;
volatile uint16_t UBRR0;
volatile uint8_t GPIOR0, GPIOR1, GPIOR2;
MockUdr UDR0;

namespace mock {
uint8_t pin_mode[NUM_PINS];
uint32_t now_us = 0;
bool interrupts_on = true;
uint8_t rx[CAP];
size_t rx_len = 0, rx_pos = 0;
uint8_t tx[CAP];
size_t tx_len = 0;
}  // namespace mock

MockUdr& MockUdr::operator=(uint8_t b) {
  if (mock::tx_len < mock::CAP) mock::tx[mock::tx_len++] = b;
  return *this;
}

MockUdr::operator uint8_t() {
  const uint8_t b = mock::rx_pos < mock::rx_len ? mock::rx[mock::rx_pos++] : 0;
  if (mock::rx_pos == mock::rx_len) {
    mock::rx_pos = mock::rx_len = 0;
    UCSR0A = static_cast<uint8_t>(UCSR0A & ~_BV(RXC0));
  }
  return b;
}

void pinMode(uint8_t pin, uint8_t mode) { mock::pin_mode[pin] = mode; }
unsigned long micros() { return mock::now_us; }
void noInterrupts() { mock::interrupts_on = false; }
void interrupts() { mock::interrupts_on = true; }
