// imrac_simavr: run the exoskeleton firmware's ELF in simavr (1.6), in lock-step with a host
// process that owns the joint dynamics.
//
//   imrac_simavr [--boot-ms 20] [--count-pc 0xADDR] [--min-edge-cycles 80] [--profile FILE]
//                FIRMWARE.elf
//
// The host writes requests on stdin and reads replies on stdout (binary, little-endian, packed);
// diagnostics go to stderr only (simavr's own messages included). Before the first request the
// MCU runs --boot-ms of simulated time (16,000 cycles per ms) with the e-stop pin LOW and every
// encoder at position 0, so that setup() has run and Serial is ready.
//
// Request 'T' (tick): u8 'T', u32 cycles, i32 start[4], i32 end[4], u8 estop, u16 n, u8 bytes[n].
//   Within the period, in order: the e-stop pin is driven (1: HIGH, 0: LOW); an encoder whose
//   position is not start[k] is moved there at the start of the period, one quadrature step per
//   --min-edge-cycles; then its steps from start[k] to end[k] are spread uniformly over the rest
//   of the period (step j of m at the middle of the j-th m-th of it); the n bytes are queued for
//   UART0 (sent back to back at the firmware's baud rate from the period's start, or after the
//   bytes still queued: simavr's byte time, 176 cycles at 1 Mbaud since it counts a parity bit;
//   what is not delivered by the end of the period stays queued); the
//   MCU runs `cycles` cycles (on an absolute timeline: the end of period i is the boot length
//   plus the sum of the cycles so far; an instruction that crosses it ends slightly later).
// Reply 'R': u8 'R', u64 cycle, f32 mean_duty[4], u8 duty[4], u8 direction[4], u8 led,
//   u32 first_tx_cycle, u32 pc_hits, u16 n, u8 bytes[n]. mean_duty is the exact time average of
//   the signed duty / 255 (+ with the direction pin LOW), re-evaluated after every instruction;
//   first_tx_cycle is counted from the period's nominal start to the first write of UDR0 in it
//   (0xFFFFFFFF if none); the bytes are those the firmware wrote to UDR0 during the period.
// Request 'S' (stats): reply u8 'S', u32 len, JSON {"cycles", "edges", "wall_s", "vectors":
//   {"<vector>": {"count", "total_cycles", "max_cycles"}}} (interrupt entry to reti, from
//   simavr's per-vector "running" IRQ).
// Request 'Q' or EOF: exit 0 (with --profile, after writing FILE: one line "0xPC cycles" per
// instruction address executed, the cycles charged to the instruction at that PC, interrupt
// entry included; for attributing cycles to functions or lines with avr-addr2line). Bad op or
// truncated request: exit 2. ELF not loadable: exit 2.
// MCU stopped (crash, sleep with interrupts off): exit 3.
//
// Duty: the Arduino PWM modes of timers 3/4 are not modelled by simavr 1.6, so the duty is read
// from the registers: COMnx1 set in TCCRnA: duty = OCRnx (low byte); else the pin is a plain
// output and the duty is 255 if its PORT bit is set, 0 if not (analogWrite(0/255) and
// digitalWrite clear COMnx1).
//
// simavr 1.6 has no pin-change interrupt on port K of the ATmega2560: this harness raises
// PCINT2 (vector 11) itself when PK0/PK1 change while PCICR.PCIE2 and their PCMSK2 bits are set.
#include <errno.h>
#include <getopt.h>
#include <inttypes.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "avr_extint.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_interrupts.h"
#include "sim_irq.h"

#define F_CPU 16000000u
#define CYCLES_PER_MS (F_CPU / 1000u)
#define NUM_MOTORS 4

// Data-space addresses (avr-libc's iom2560.h; I/O registers are at 0x20 + their I/O address).
#define R_PORTA 0x22
#define R_PORTB 0x25
#define R_PORTE 0x2E
#define R_PCIFR 0x3B
#define R_PCICR 0x68
#define R_PCMSK2 0x6D
#define R_TCCR3A 0x90
#define R_OCR3AL 0x98
#define R_TCCR4A 0xA0
#define R_OCR4AL 0xA8
#define R_OCR4BL 0xAA
#define R_OCR4CL 0xAC
#define R_PORTH 0x102
#define PCINT2_VECTOR 11
#define PCIE2_BIT 2
#define PCIF2_BIT 2

// Motor k: PWM pin (timer register, COMnx1 bit, OCRnxL, PORT and bit when not in PWM mode),
// direction PA0..PA3.
static const struct {
  uint16_t tccr;
  uint8_t com_bit;
  uint16_t ocr;
  uint16_t port;
  uint8_t port_bit;
} PWM[NUM_MOTORS] = {
    {R_TCCR3A, 7, R_OCR3AL, R_PORTE, 3},  // pin 5, OC3A, PE3
    {R_TCCR4A, 7, R_OCR4AL, R_PORTH, 3},  // pin 6, OC4A, PH3
    {R_TCCR4A, 5, R_OCR4BL, R_PORTH, 4},  // pin 7, OC4B, PH4
    {R_TCCR4A, 3, R_OCR4CL, R_PORTH, 5},  // pin 8, OC4C, PH5
};

// Inputs the harness drives: ports C (e-stop PC7), D, E, K (encoders).
enum { IN_C, IN_D, IN_E, IN_K, IN_COUNT };
static const char IN_NAMES[IN_COUNT] = {'C', 'D', 'E', 'K'};

// Encoder k: channel A and B (input port index, bit).
static const struct {
  uint8_t port_a, bit_a, port_b, bit_b;
} ENC[NUM_MOTORS] = {
    {IN_E, 4, IN_E, 5},  // pins 2 (INT4) / 3 (INT5)
    {IN_D, 3, IN_D, 2},  // pins 18 (INT3) / 19 (INT2)
    {IN_D, 1, IN_D, 0},  // pins 20 (INT1) / 21 (INT0)
    {IN_K, 0, IN_K, 1},  // A8 (PCINT16) / A9 (PCINT17)
};
#define ESTOP_PORT IN_C
#define ESTOP_BIT 7

static avr_t *avr;
static FILE *out;  // the replies (the original stdout); fd 1 is stderr from then on
static struct timespec wall_start;

static uint8_t in_mask[IN_COUNT], in_value[IN_COUNT];
static avr_irq_t *in_irq[IN_COUNT][8];
static avr_int_vector_t pcint2 = {
    .vector = PCINT2_VECTOR,
    .enable = AVR_IO_REGBIT(R_PCICR, PCIE2_BIT),
    .raised = AVR_IO_REGBIT(R_PCIFR, PCIF2_BIT),
};

static int32_t enc_pos[NUM_MOTORS];
static uint64_t total_edges;

// UART0 input queue (host -> MCU) and output of the current period (MCU -> host).
static uint8_t *rxq;
static size_t rxq_len, rxq_head, rxq_cap;
static avr_uart_t *uart0;  // simavr's UART0 (its input FIFO is read to know when it has room)
static avr_irq_t *uart_in;
static uint8_t *txbuf;
static size_t tx_len, tx_cap;
static uint64_t period_t0;  // nominal start of the current period
static uint32_t first_tx;

#define PROFILE_WORDS (128u * 1024u)
static uint64_t *profile;  // --profile: cycles by word address of the instruction
static const char *profile_path;

static void profile_write(void) {
  FILE *f = fopen(profile_path, "w");
  if (!f) return;
  for (uint32_t w = 0; w < PROFILE_WORDS; ++w)
    if (profile[w]) fprintf(f, "0x%x %" PRIu64 "\n", 2 * w, profile[w]);
  fclose(f);
}

static uint32_t count_pc;
static int count_pc_on;
static uint32_t pc_hits;

// Interrupt statistics by vector number.
static struct {
  uint64_t count, total, max, entered;
  int running;
} vec_stats[64];

// Signed duty tracking (exact integral over the period).
static int cur_signed[NUM_MOTORS];
static int64_t duty_acc[NUM_MOTORS];
static uint64_t duty_last[NUM_MOTORS];

static void die(int code, const char *fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  fputs("imrac_simavr: ", stderr);
  vfprintf(stderr, fmt, ap);
  fputc('\n', stderr);
  va_end(ap);
  exit(code);
}

static void logger(avr_t *a, const int level, const char *fmt, va_list ap) {
  (void)a;
  if (level > LOG_WARNING) return;
  vfprintf(stderr, fmt, ap);
}

static void no_sleep(avr_t *a, avr_cycle_count_t how_long) {
  (void)a;
  (void)how_long;
}

// ---- inputs -----------------------------------------------------------------------------------

static void drive_pin(int port, int bit, int level) {
  const uint8_t m = (uint8_t)(1u << bit);
  const uint8_t old = in_value[port];
  in_mask[port] |= m;
  in_value[port] = (uint8_t)(level ? (old | m) : (old & ~m));
  // The external level survives the firmware's PORT/DDR writes (simavr re-applies the internal
  // pull-ups on each of them unless an external level is set).
  avr_ioport_external_t ext = {.name = (unsigned)IN_NAMES[port] & 0x7f,
                               .mask = in_mask[port],
                               .value = in_value[port]};
  avr_ioctl(avr, AVR_IOCTL_IOPORT_SET_EXTERNAL(IN_NAMES[port]), &ext);
  avr_raise_irq(in_irq[port][bit], level ? 1 : 0);
  if (port == IN_K && ((old ^ in_value[port]) & m) && (avr->data[R_PCICR] & (1u << PCIE2_BIT)) &&
      (avr->data[R_PCMSK2] & m))
    avr_raise_interrupt(avr, &pcint2);
}

// Channel state (A << 1 | B) of position p: 00, 01, 11, 10 for p mod 4 = 0, 1, 2, 3.
static uint8_t quad_state(int32_t p) {
  static const uint8_t seq[4] = {0, 1, 3, 2};
  return seq[((p % 4) + 4) % 4];
}

static void encoder_set(int k, int32_t p) {
  const uint8_t s = quad_state(p);
  drive_pin(ENC[k].port_a, ENC[k].bit_a, (s >> 1) & 1);
  drive_pin(ENC[k].port_b, ENC[k].bit_b, s & 1);
  enc_pos[k] = p;
}

// One quadrature step (one channel changes).
static void encoder_step(int k, int dir) {
  const int32_t p = enc_pos[k] + dir;
  const uint8_t was = quad_state(enc_pos[k]), s = quad_state(p);
  if ((was ^ s) & 2) drive_pin(ENC[k].port_a, ENC[k].bit_a, (s >> 1) & 1);
  if ((was ^ s) & 1) drive_pin(ENC[k].port_b, ENC[k].bit_b, s & 1);
  enc_pos[k] = p;
  total_edges++;
}

// ---- UART0 ------------------------------------------------------------------------------------

static void uart_out_hook(avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  (void)param;
  if (tx_len == tx_cap) {
    tx_cap = tx_cap ? 2 * tx_cap : 256;
    txbuf = realloc(txbuf, tx_cap);
    if (!txbuf) die(3, "out of memory");
  }
  if (tx_len == 0 && first_tx == UINT32_MAX) {
    const uint64_t dt = avr->cycle - period_t0;
    first_tx = dt > 0xFFFFFFFEu ? 0xFFFFFFFEu : (uint32_t)dt;
  }
  txbuf[tx_len++] = (uint8_t)value;
}

// The host's bytes go on the line back to back at the firmware's baud rate: byte k of a burst is
// handed to simavr's UART at t0 + k * (its cycles per byte), and simavr makes it readable one byte
// time after that, as a real UART would. (simavr's own flow control is not used: it signals XON
// only when the firmware polls UCSR0A with the FIFO empty, and any byte already in its 64-entry
// FIFO is readable at once, so filling the FIFO ahead would deliver a backlog faster than the
// line.) If the firmware does not read them, bytes pile up in the FIFO (a real UART would overrun
// after two); the harness holds back only when the FIFO is full.
static uint64_t rx_next;  // when the next queued byte goes on the line

static inline int uart_room(void) {
  const uart_fifo_t *f = &uart0->input;
  const int full = f->read == ((f->write + 1) & (uart_fifo_fifo_size - 1));
  return (avr->data[uart0->rxen.reg] & (1u << uart0->rxen.bit)) && !full;
}

static void uart_feed(void) {
  if (avr->cycle < rx_next || !uart_room()) return;
  avr_raise_irq(uart_in, rxq[rxq_head++]);
  rx_next = (rx_next + uart0->cycles_per_byte > avr->cycle ? rx_next : avr->cycle) +
            uart0->cycles_per_byte;
  if (rxq_head == rxq_len) rxq_head = rxq_len = 0;
}

static void rxq_push(const uint8_t *b, size_t n) {
  if (rxq_head > 0 && rxq_head == rxq_len) rxq_head = rxq_len = 0;
  if (rxq_len + n > rxq_cap) {
    if (rxq_head > 0) {  // compact
      memmove(rxq, rxq + rxq_head, rxq_len - rxq_head);
      rxq_len -= rxq_head;
      rxq_head = 0;
    }
    while (rxq_len + n > rxq_cap) rxq_cap = rxq_cap ? 2 * rxq_cap : 1024;
    rxq = realloc(rxq, rxq_cap);
    if (!rxq) die(3, "out of memory");
  }
  memcpy(rxq + rxq_len, b, n);
  rxq_len += n;
}

// ---- interrupts -------------------------------------------------------------------------------

static void int_running_hook(avr_irq_t *irq, uint32_t value, void *param) {
  (void)irq;
  const uint8_t v = (uint8_t)(uintptr_t)param;
  if (value) {
    vec_stats[v].entered = avr->cycle;
    vec_stats[v].running = 1;
  } else if (vec_stats[v].running) {
    const uint64_t dt = avr->cycle - vec_stats[v].entered;
    vec_stats[v].running = 0;
    vec_stats[v].count++;
    vec_stats[v].total += dt;
    if (dt > vec_stats[v].max) vec_stats[v].max = dt;
  }
}

// ---- outputs ----------------------------------------------------------------------------------

static uint8_t duty_of(int k) {
  const uint8_t *d = avr->data;
  if (d[PWM[k].tccr] & (1u << PWM[k].com_bit)) return d[PWM[k].ocr];
  return (d[PWM[k].port] & (1u << PWM[k].port_bit)) ? 255 : 0;
}

static uint8_t direction_of(int k) { return (avr->data[R_PORTA] >> k) & 1; }

static int signed_duty(int k) {
  const int d = duty_of(k);
  return direction_of(k) ? -d : d;
}

static void duty_reset(void) {
  for (int k = 0; k < NUM_MOTORS; ++k) {
    cur_signed[k] = signed_duty(k);
    duty_acc[k] = 0;
    duty_last[k] = avr->cycle;
  }
}

static inline void duty_track(void) {
  for (int k = 0; k < NUM_MOTORS; ++k) {
    const int s = signed_duty(k);
    if (s != cur_signed[k]) {
      duty_acc[k] += (int64_t)cur_signed[k] * (int64_t)(avr->cycle - duty_last[k]);
      duty_last[k] = avr->cycle;
      cur_signed[k] = s;
    }
  }
}

// ---- running ----------------------------------------------------------------------------------

static inline void step(void) {
  if (count_pc_on && avr->pc == count_pc) pc_hits++;
  if (rxq_len) uart_feed();
  const uint32_t pc0 = avr->pc;
  const uint64_t c0 = avr->cycle;
  const int state = avr_run(avr);
  if (profile && pc0 < PROFILE_WORDS * 2) profile[pc0 / 2] += avr->cycle - c0;
  if (state == cpu_Done || state == cpu_Crashed)
    die(3, "MCU stopped (state %d) at cycle %" PRIu64 ", pc 0x%x", state, (uint64_t)avr->cycle,
        (unsigned)avr->pc);
  duty_track();
}

static void run_until(uint64_t t) {
  while (avr->cycle < t) step();
}

// Edges of one encoder in one period: `nc` catch-up steps in direction `dc` at t0 + i * spacing,
// then `nm` steps in direction `dm`, the j-th at the middle of the j-th nm-th of the rest.
typedef struct {
  uint64_t t0, rest0, rest_len;
  uint64_t spacing;
  uint32_t nc, nm, i;
  int dc, dm;
} edge_plan_t;

static uint64_t edge_time(const edge_plan_t *e) {
  if (e->i < e->nc) return e->t0 + (uint64_t)e->i * e->spacing;
  const uint64_t j = e->i - e->nc;
  return e->rest0 + ((2 * j + 1) * e->rest_len) / (2 * (uint64_t)e->nm);
}

static uint32_t min_edge_cycles = 80;

static void plan_edges(edge_plan_t *e, int32_t cur, int32_t start, int32_t end, uint64_t t0,
                       uint32_t cycles) {
  const int64_t dcatch = (int64_t)start - cur, dmove = (int64_t)end - start;
  e->t0 = t0;
  e->i = 0;
  e->nc = (uint32_t)(dcatch < 0 ? -dcatch : dcatch);
  e->nm = (uint32_t)(dmove < 0 ? -dmove : dmove);
  e->dc = dcatch < 0 ? -1 : 1;
  e->dm = dmove < 0 ? -1 : 1;
  e->spacing = min_edge_cycles;
  if ((uint64_t)e->nc * e->spacing >= cycles) {  // does not fit: squeeze everything in
    e->spacing = cycles / ((uint64_t)e->nc + e->nm + 1);
    fprintf(stderr, "imrac_simavr: %u catch-up edges do not fit in %u cycles at %u apart\n",
            e->nc, cycles, min_edge_cycles);
  }
  e->rest0 = t0 + (uint64_t)e->nc * e->spacing;
  e->rest_len = t0 + cycles - e->rest0;
}

static uint64_t timeline;  // nominal end of the last period

static void run_period(uint32_t cycles, const int32_t start[NUM_MOTORS],
                       const int32_t end[NUM_MOTORS]) {
  const uint64_t t0 = timeline, t_end = timeline + cycles;
  edge_plan_t plan[NUM_MOTORS];
  for (int k = 0; k < NUM_MOTORS; ++k) plan_edges(&plan[k], enc_pos[k], start[k], end[k], t0, cycles);
  for (;;) {
    uint64_t next = t_end;
    for (int k = 0; k < NUM_MOTORS; ++k) {
      if (plan[k].i < plan[k].nc + plan[k].nm) {
        const uint64_t t = edge_time(&plan[k]);
        if (t < next) next = t;
      }
    }
    run_until(next);
    int any = 0;
    for (int k = 0; k < NUM_MOTORS; ++k) {
      edge_plan_t *e = &plan[k];
      while (e->i < e->nc + e->nm && edge_time(e) <= avr->cycle) {
        encoder_step(k, e->i < e->nc ? e->dc : e->dm);
        e->i++;
        any = 1;
      }
    }
    if (!any && next == t_end) break;
  }
  timeline = t_end;
}

// ---- protocol ---------------------------------------------------------------------------------

static int read_exact(void *buf, size_t n) {  // 1: done, 0: EOF before the first byte
  size_t got = 0;
  while (got < n) {
    const size_t r = fread((uint8_t *)buf + got, 1, n - got, stdin);
    if (r == 0) {
      if (got == 0) return 0;
      die(2, "truncated request (%zu of %zu bytes)", got, n);
    }
    got += r;
  }
  return 1;
}

static uint32_t le32(const uint8_t *p) {
  return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static void put(const void *p, size_t n) {
  if (fwrite(p, 1, n, out) != n) die(3, "write to stdout failed: %s", strerror(errno));
}

static void put_u8(uint8_t v) { put(&v, 1); }

static void put_le(uint64_t v, int n) {
  uint8_t b[8];
  for (int i = 0; i < n; ++i) b[i] = (uint8_t)(v >> (8 * i));
  put(b, (size_t)n);
}

static void put_f32(float f) {
  uint32_t u;
  memcpy(&u, &f, 4);
  put_le(u, 4);
}

static void do_tick(void) {
  uint8_t h[4 + 16 + 16 + 1 + 2];
  if (!read_exact(h, sizeof h)) die(2, "truncated request (tick header)");
  const uint32_t cycles = le32(h);
  int32_t start[NUM_MOTORS], end[NUM_MOTORS];
  for (int k = 0; k < NUM_MOTORS; ++k) {
    start[k] = (int32_t)le32(h + 4 + 4 * k);
    end[k] = (int32_t)le32(h + 20 + 4 * k);
  }
  const uint8_t estop = h[36];
  const uint16_t n = (uint16_t)(h[37] | h[38] << 8);
  static uint8_t data[65536];
  if (n && !read_exact(data, n)) die(2, "truncated request (tick data)");

  period_t0 = timeline;
  const uint64_t actual_t0 = avr->cycle;  // >= period_t0: the last instruction may have crossed it
  tx_len = 0;
  first_tx = UINT32_MAX;
  pc_hits = 0;
  duty_reset();
  drive_pin(ESTOP_PORT, ESTOP_BIT, estop ? 1 : 0);
  rxq_push(data, n);
  run_period(cycles, start, end);

  for (int k = 0; k < NUM_MOTORS; ++k)
    duty_acc[k] += (int64_t)cur_signed[k] * (int64_t)(avr->cycle - duty_last[k]);
  const double len = (double)(avr->cycle - actual_t0);
  put_u8('R');
  put_le(avr->cycle, 8);
  for (int k = 0; k < NUM_MOTORS; ++k)
    put_f32(len > 0 ? (float)((double)duty_acc[k] / (255.0 * len)) : (float)cur_signed[k] / 255.0f);
  for (int k = 0; k < NUM_MOTORS; ++k) put_u8(duty_of(k));
  for (int k = 0; k < NUM_MOTORS; ++k) put_u8(direction_of(k));
  put_u8((avr->data[R_PORTB] >> 7) & 1);
  put_le(first_tx, 4);
  put_le(pc_hits, 4);
  const size_t nt = tx_len > 0xFFFF ? 0xFFFF : tx_len;
  if (tx_len > nt) fprintf(stderr, "imrac_simavr: %zu TX bytes in one period, kept 65535\n", tx_len);
  put_le(nt, 2);
  put(txbuf, nt);
  fflush(out);
}

static void do_stats(void) {
  struct timespec now;
  clock_gettime(CLOCK_MONOTONIC, &now);
  const double wall = (double)(now.tv_sec - wall_start.tv_sec) +
                      1e-9 * (double)(now.tv_nsec - wall_start.tv_nsec);
  char buf[16384];
  size_t n = 0;
  n += (size_t)snprintf(buf + n, sizeof buf - n,
                        "{\"cycles\": %" PRIu64 ", \"edges\": %" PRIu64
                        ", \"wall_s\": %.6f, \"vectors\": {",
                        (uint64_t)avr->cycle, total_edges, wall);
  int first = 1;
  for (int v = 0; v < 64; ++v) {
    if (!vec_stats[v].count) continue;
    n += (size_t)snprintf(buf + n, sizeof buf - n,
                          "%s\"%d\": {\"count\": %" PRIu64 ", \"total_cycles\": %" PRIu64
                          ", \"max_cycles\": %" PRIu64 "}",
                          first ? "" : ", ", v, vec_stats[v].count, vec_stats[v].total,
                          vec_stats[v].max);
    first = 0;
  }
  n += (size_t)snprintf(buf + n, sizeof buf - n, "}}");
  put_u8('S');
  put_le(n, 4);
  put(buf, n);
  fflush(out);
}

static void usage(void) {
  fprintf(stderr,
          "usage: imrac_simavr [--boot-ms 20] [--count-pc 0xADDR] [--min-edge-cycles 80] "
          "[--profile FILE] FIRMWARE.elf\n");
  exit(2);
}

static unsigned long parse_num(const char *s, const char *what) {
  char *endp;
  errno = 0;
  const unsigned long v = strtoul(s, &endp, 0);
  if (errno || !*s || *endp) die(2, "bad %s: %s", what, s);
  return v;
}

int main(int argc, char **argv) {
  uint32_t boot_ms = 20;
  static const struct option opts[] = {
      {"boot-ms", required_argument, NULL, 'b'},
      {"count-pc", required_argument, NULL, 'p'},
      {"min-edge-cycles", required_argument, NULL, 'm'},
      {"profile", required_argument, NULL, 'P'},
      {"help", no_argument, NULL, 'h'},
      {NULL, 0, NULL, 0},
  };
  int c;
  while ((c = getopt_long(argc, argv, "", opts, NULL)) != -1) {
    switch (c) {
      case 'b': boot_ms = (uint32_t)parse_num(optarg, "--boot-ms"); break;
      case 'p':
        count_pc = (uint32_t)parse_num(optarg, "--count-pc");
        count_pc_on = 1;
        break;
      case 'm':
        min_edge_cycles = (uint32_t)parse_num(optarg, "--min-edge-cycles");
        if (!min_edge_cycles) die(2, "--min-edge-cycles must be > 0");
        break;
      case 'P':
        profile_path = optarg;
        profile = calloc(PROFILE_WORDS, sizeof *profile);
        if (!profile) die(3, "out of memory");
        atexit(profile_write);
        break;
      default: usage();
    }
  }
  if (optind != argc - 1) usage();
  const char *elf = argv[optind];
  clock_gettime(CLOCK_MONOTONIC, &wall_start);

  // Replies go to the original stdout; anything simavr prints goes to stderr.
  const int out_fd = dup(1);
  if (out_fd < 0 || dup2(2, 1) < 0) die(3, "dup: %s", strerror(errno));
  out = fdopen(out_fd, "wb");
  if (!out) die(3, "fdopen: %s", strerror(errno));
  avr_global_logger_set(logger);

  // simavr's ELF reader does not check what it is given: check the magic first.
  FILE *f = fopen(elf, "rb");
  unsigned char magic[4] = {0};
  if (!f || fread(magic, 1, 4, f) != 4 || memcmp(magic, "\x7f" "ELF", 4) != 0)
    die(2, "cannot load %s: %s", elf, f ? "not an ELF file" : strerror(errno));
  fclose(f);
  elf_firmware_t fw;
  memset(&fw, 0, sizeof fw);
  if (elf_read_firmware(elf, &fw) != 0 || fw.flashsize == 0) die(2, "cannot load %s", elf);
  strcpy(fw.mmcu, "atmega2560");
  fw.frequency = F_CPU;

  avr = avr_make_mcu_by_name(fw.mmcu);
  if (!avr) die(2, "simavr has no %s", fw.mmcu);
  avr_init(avr);
  avr_load_firmware(avr, &fw);
  avr->frequency = F_CPU;
  avr->sleep = no_sleep;  // never pace simulated time to the wall clock
  avr->log = LOG_WARNING;

  // Edge-triggered external interrupts (the default, repeated level polling is ~40x slower).
  for (uint8_t i = 0; i < 8; ++i) avr_extint_set_strict_lvl_trig(avr, i, 0);

  avr_register_vector(avr, &pcint2);
  for (int i = 0; i < avr->interrupts.vector_count; ++i) {
    avr_int_vector_t *v = avr->interrupts.vector[i];
    if (v->vector < 64)
      avr_irq_register_notify(v->irq + AVR_INT_IRQ_RUNNING, int_running_hook,
                              (void *)(uintptr_t)v->vector);
  }

  for (int p = 0; p < IN_COUNT; ++p)
    for (int b = 0; b < 8; ++b)
      in_irq[p][b] = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(IN_NAMES[p]), b);

  uint32_t uart_flags = 0;  // no usleep on polling, no console echo
  avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &uart_flags);
  uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
  avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                          uart_out_hook, NULL);
  for (avr_io_t *io = avr->io_port; io; io = io->next)
    if (io->kind && !strcmp(io->kind, "uart") && ((avr_uart_t *)io)->name == '0')
      uart0 = (avr_uart_t *)io;
  if (!uart0) die(2, "simavr has no UART0");

  drive_pin(ESTOP_PORT, ESTOP_BIT, 0);
  for (int k = 0; k < NUM_MOTORS; ++k) encoder_set(k, 0);

  timeline = (uint64_t)boot_ms * CYCLES_PER_MS;
  run_until(timeline);
  tx_len = 0;

  for (;;) {
    uint8_t op;
    if (!read_exact(&op, 1)) return 0;
    switch (op) {
      case 'T': do_tick(); break;
      case 'S': do_stats(); break;
      case 'Q': return 0;
      default: die(2, "bad op 0x%02x", op);
    }
  }
}
