// Minimal stand-in for the Arduino AVR core's Arduino.h, so that tests/test_firmware_sketch.py can
// compile firmware/imrac_exo/imrac_exo.ino with the host g++ (-Wall -Wextra -Werror) and run its
// setup()/loop() against simulated pins. Only what the sketch uses; pin numbers as on the Mega
// 2560. State lives in namespace mock (Arduino.cpp) for the smoke test to drive and inspect.
#ifndef IMRAC_ARDUINO_MOCK_H
#define IMRAC_ARDUINO_MOCK_H

#include <stddef.h>
#include <stdint.h>

typedef uint8_t byte;
typedef bool boolean;

#define HIGH 0x1
#define LOW 0x0
#define INPUT 0x0
#define OUTPUT 0x1
#define INPUT_PULLUP 0x2
#define CHANGE 1
#define FALLING 2
#define RISING 3
#define NOT_AN_INTERRUPT -1
#define LED_BUILTIN 13
#define A8 62
#define A9 63

#define _BV(bit) (1 << (bit))
#define PCIE2 2
#define PCIF2 2
#define PCINT16 0
#define PCINT17 1
#define ISR(vector) extern "C" void vector(void)
#define PCINT2_vect mock_pcint2_vect

namespace mock {
const int NUM_PINS = 70;
const int NUM_INTERRUPTS = 6;
extern uint8_t pin_mode[NUM_PINS];
extern uint8_t pin_out[NUM_PINS];          // digitalWrite level
extern int pwm[NUM_PINS];                  // analogWrite value, -1 if never written
extern volatile uint8_t pin_in[NUM_PINS];  // input level, read by digitalRead and the port regs
extern void (*isr[NUM_INTERRUPTS])();      // attachInterrupt handlers by interrupt number
extern int isr_mode[NUM_INTERRUPTS];
extern uint32_t now_us;
extern bool interrupts_on;
}  // namespace mock

extern volatile uint8_t PCICR;
extern volatile uint8_t PCIFR;
extern volatile uint8_t PCMSK2;
extern volatile uint8_t TCCR3B;
extern volatile uint8_t TCCR4B;
extern "C" void mock_pcint2_vect(void);

void pinMode(uint8_t pin, uint8_t mode);
void digitalWrite(uint8_t pin, uint8_t value);
int digitalRead(uint8_t pin);
void analogWrite(uint8_t pin, int value);
int digitalPinToInterrupt(uint8_t pin);
void attachInterrupt(uint8_t interrupt, void (*handler)(), int mode);
unsigned long micros();
unsigned long millis();
void noInterrupts();
void interrupts();

// The mock gives every pin its own one-bit "port": port number = pin, mask = 1.
inline uint8_t digitalPinToPort(uint8_t pin) { return pin; }
inline uint8_t digitalPinToBitMask(uint8_t pin) {
  (void)pin;
  return 1;
}
inline volatile uint8_t* portInputRegister(uint8_t port) { return &mock::pin_in[port]; }

class MockSerial {
 public:
  void begin(unsigned long baud) { baud_ = baud; }
  int available() const { return static_cast<int>(rx_len_ - rx_pos_); }
  int read() { return rx_pos_ < rx_len_ ? rx_[rx_pos_++] : -1; }
  size_t write(uint8_t b);
  size_t write(const uint8_t* p, size_t n);

  // Test side.
  unsigned long baud() const { return baud_; }
  void push_rx(const uint8_t* p, size_t n);  // bytes "from the host"
  size_t take_tx(uint8_t* out, size_t cap);  // bytes "to the host", then clears them

 private:
  static const size_t CAP = 4096;
  unsigned long baud_ = 0;
  uint8_t rx_[CAP] = {};
  size_t rx_len_ = 0;
  size_t rx_pos_ = 0;
  uint8_t tx_[CAP] = {};
  size_t tx_len_ = 0;
};

extern MockSerial Serial;

#endif  // IMRAC_ARDUINO_MOCK_H
