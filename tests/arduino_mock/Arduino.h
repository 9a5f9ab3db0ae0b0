// Minimal stand-in for the Arduino AVR core's Arduino.h (and the avr-libc registers the sketch
// uses directly), so that tests/test_firmware_sketch.py can compile
// firmware/imrac_exo/imrac_exo.ino with the host g++ (-Wall -Wextra -Werror) and run its
// setup()/loop() against simulated registers. Only what the sketch uses; pin numbers and register
// bits as on the Mega 2560. The I/O registers are plain variables; UDR0 is an object whose writes
// go to a TX log and whose reads come from an RX queue. The interrupt vectors are plain functions
// (mock_*_vect) that the smoke test calls as the hardware would. State lives in namespace mock
// (Arduino.cpp) for the smoke test to drive and inspect.
#ifndef IMRAC_ARDUINO_MOCK_H
#define IMRAC_ARDUINO_MOCK_H

#include <stddef.h>
#include <stdint.h>

#ifndef F_CPU
#define F_CPU 16000000UL
#endif

typedef uint8_t byte;
typedef bool boolean;

#define HIGH 0x1
#define LOW 0x0
#define INPUT 0x0
#define OUTPUT 0x1
#define INPUT_PULLUP 0x2
#define LED_BUILTIN 13
#define A8 62
#define A9 63

#define _BV(bit) (1 << (bit))

// Interrupt vectors: ISR(name) defines the mock function the name stands for.
#define ISR(vector) extern "C" void vector(void)
#define INT0_vect mock_int0_vect
#define INT1_vect mock_int1_vect
#define INT2_vect mock_int2_vect
#define INT3_vect mock_int3_vect
#define INT4_vect mock_int4_vect
#define INT5_vect mock_int5_vect
#define PCINT2_vect mock_pcint2_vect
#define USART0_RX_vect mock_usart0_rx_vect
#define USART0_UDRE_vect mock_usart0_udre_vect
extern "C" void mock_int0_vect(void);
extern "C" void mock_int1_vect(void);
extern "C" void mock_int2_vect(void);
extern "C" void mock_int3_vect(void);
extern "C" void mock_int4_vect(void);
extern "C" void mock_int5_vect(void);
extern "C" void mock_pcint2_vect(void);
extern "C" void mock_usart0_rx_vect(void);
extern "C" void mock_usart0_udre_vect(void);

// Register bits (avr-libc's iom2560.h).
#define INT0 0
#define INT1 1
#define INT2 2
#define INT3 3
#define INT4 4
#define INT5 5
#define ISC00 0
#define ISC10 2
#define ISC20 4
#define ISC30 6
#define ISC40 0
#define ISC50 2
#define PCIE2 2
#define PCIF2 2
#define PCINT16 0
#define PCINT17 1
#define COM3A1 7
#define COM4A1 7
#define COM4B1 5
#define COM4C1 3
#define RXC0 7
#define UDRE0 5
#define U2X0 1
#define RXCIE0 7
#define UDRIE0 5
#define RXEN0 4
#define TXEN0 3
#define UCSZ01 2
#define UCSZ00 1

// UART0's data register: writes are transmitted (mock::tx), reads take the next byte the host
// sent (mock::rx) and keep UCSR0A.RXC0 set while more are waiting, as the UART's FIFO does.
struct MockUdr {
  MockUdr& operator=(uint8_t b);
  operator uint8_t();
};

extern volatile uint8_t PINC, PIND, PINE, PINK;
extern volatile uint8_t PORTA, PORTB, PORTE, PORTH;
extern volatile uint8_t TCCR3A, TCCR3B, TCCR4A, TCCR4B;
extern volatile uint16_t OCR3A, OCR4A, OCR4B, OCR4C;
extern volatile uint8_t EICRA, EICRB, EIMSK, EIFR;
extern volatile uint8_t PCICR, PCIFR, PCMSK2;
extern volatile uint8_t UCSR0A, UCSR0B, UCSR0C;
extern volatile uint16_t UBRR0;
extern volatile uint8_t GPIOR0, GPIOR1, GPIOR2;
extern MockUdr UDR0;

namespace mock {
const int NUM_PINS = 70;
const size_t CAP = 4096;
extern uint8_t pin_mode[NUM_PINS];
extern uint32_t now_us;
extern bool interrupts_on;
extern uint8_t rx[CAP];  // bytes "from the host" not yet read from UDR0
extern size_t rx_len, rx_pos;
extern uint8_t tx[CAP];  // bytes written to UDR0
extern size_t tx_len;
}  // namespace mock

void pinMode(uint8_t pin, uint8_t mode);
unsigned long micros();
void noInterrupts();
void interrupts();

#endif  // IMRAC_ARDUINO_MOCK_H
