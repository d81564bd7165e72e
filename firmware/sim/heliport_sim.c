/*
 * Run the heliport firmware on a simulated ATmega8 (simavr 1.6), paced to real time.
 *
 *   heliport_sim FIRMWARE.elf [--fast | --speed K] [--no-feedback]
 *
 * stdout, one line each:
 *   PORT /dev/pts/N            first line: UART0 on this pseudo-terminal
 *   PULSE servo t_us width_us  every servo pulse, t_us = simulated time of its rising edge
 * stdin, one line each (the centering mechanics acting on the flaps):
 *   JAM servo us               the flap cannot pass us (a hull in its way): it stalls there
 *   FREE servo                 the flap moves freely again
 *
 * Each servo follows its last pulse (the firmware ramps slower than an HS-485HB turns), held
 * short by a jam; its potentiometer feeds ADC0..3 with 0.5 V at 600 us .. 4.5 V at 2400 us
 * (AVCC = 5 V).  --no-feedback: no potentiometers (the wipers read 0 V).
 *
 * Dies with its parent (PR_SET_PDEATHSIG) and on a closed stdout (EPIPE), so a test that
 * fails leaves nothing behind.  --fast runs flat out instead of at real time; --speed K
 * paces the simulation to K times real time (the firmware's own timeouts scale with it).
 * Traps worked around (docs/heliport.md): the UART's poll-sleep flag is cleared; repeated
 * same-level pin notifications (any PORTD write re-raises every pin) are ignored; simavr's
 * own real-time sleep is replaced by this pacing.  The pseudo-terminal is bridged here, in
 * the simulation's own thread, every simulated millisecond (simavr's threaded uart_pty loses
 * its XON under a flood and then never feeds the UART again).
 */
#define _GNU_SOURCE
#include <errno.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <time.h>
#include <unistd.h>

#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <termios.h>

#include "avr_adc.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"

#define N_SERVO 4
#define F_CPU 8000000UL

static avr_t *avr;
static int level[N_SERVO];
static avr_cycle_count_t rise[N_SERVO];
static double servo_us[N_SERVO] = {600, 600, 600, 600}; /* where each flap is */
static double jam_us[N_SERVO] = {1e9, 1e9, 1e9, 1e9};    /* how far it can close */
static int feedback = 1;

static void feed_adc(int i)
{
    uint32_t mv = feedback ? (uint32_t)(500.0 + (servo_us[i] - 600.0) * 4000.0 / 1800.0 + 0.5)
                           : 0;
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + i), mv);
}

static void move_servo(int i, double w_us)
{
    servo_us[i] = w_us < jam_us[i] ? w_us : jam_us[i];
    feed_adc(i);
}

/* ---- the serial line: a pseudo-terminal bridged to UART0 without threads ---------------- */
static int pty_master = -1;
static uint8_t rx_bytes[4096], tx_bytes[4096]; /* host -> AVR, AVR -> host */
static size_t rx_len, tx_len;
static int uart_off; /* the UART's input fifo is full (XOFF) */
static avr_irq_t *uart_in;

static void feed_uart(void)
{
    size_t k = 0;
    while (!uart_off && k < rx_len) avr_raise_irq(uart_in, rx_bytes[k++]);
    memmove(rx_bytes, rx_bytes + k, rx_len - k);
    rx_len -= k;
}

static void on_xon(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq, (void)value, (void)param;
    uart_off = 0;
    feed_uart();
}

static void on_xoff(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq, (void)value, (void)param;
    uart_off = 1;
}

static void on_uart_out(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq, (void)param;
    if (tx_len < sizeof tx_bytes) tx_bytes[tx_len++] = (uint8_t)value; /* else: dropped */
}

static void pump_pty(void)
{
    if (rx_len < sizeof rx_bytes) {
        ssize_t n = read(pty_master, rx_bytes + rx_len, sizeof rx_bytes - rx_len);
        if (n > 0) rx_len += (size_t)n; /* (EAGAIN: nothing; EIO: no host attached) */
    }
    feed_uart();
    if (tx_len) {
        ssize_t n = write(pty_master, tx_bytes, tx_len);
        if (n > 0) {
            memmove(tx_bytes, tx_bytes + n, tx_len - (size_t)n);
            tx_len -= (size_t)n;
        } else if (n < 0 && errno == EIO) {
            tx_len = 0; /* no host: the bytes go nowhere, as on an unplugged cable */
        }
    }
}

static const char *open_pty(void)
{
    int slave;
    static char name[64];
    struct termios tio;
    if (openpty(&pty_master, &slave, name, NULL, NULL) != 0) return NULL;
    tcgetattr(slave, &tio);
    cfmakeraw(&tio);
    tcsetattr(slave, TCSANOW, &tio);
    /* the slave stays open here too: the master never sees a hang-up between host sessions */
    fcntl(pty_master, F_SETFL, fcntl(pty_master, F_GETFL) | O_NONBLOCK);
    return name;
}

/* stdin commands, read without blocking */
static char cmd_buf[256];
static size_t cmd_len;
static int stdin_open = 1;

static void read_commands(void)
{
    struct pollfd p = {0, POLLIN, 0};
    while (stdin_open && poll(&p, 1, 0) > 0 && (p.revents & (POLLIN | POLLHUP))) {
        ssize_t n = read(0, cmd_buf + cmd_len, sizeof cmd_buf - 1 - cmd_len);
        if (n <= 0) { /* EOF: no more commands */
            stdin_open = 0;
            return;
        }
        cmd_len += (size_t)n;
        cmd_buf[cmd_len] = 0;
        char *nl;
        while ((nl = strchr(cmd_buf, '\n')) != NULL) {
            *nl = 0;
            int i;
            double us;
            if (sscanf(cmd_buf, "JAM %d %lf", &i, &us) == 2 && i >= 0 && i < N_SERVO) {
                jam_us[i] = us;
                move_servo(i, servo_us[i]);
            } else if (sscanf(cmd_buf, "FREE %d", &i) == 1 && i >= 0 && i < N_SERVO) {
                jam_us[i] = 1e9;
            }
            size_t used = (size_t)(nl - cmd_buf) + 1;
            memmove(cmd_buf, nl + 1, cmd_len - used + 1);
            cmd_len -= used;
        }
        if (cmd_len >= sizeof cmd_buf - 1) cmd_len = 0; /* an overlong line: dropped */
    }
}

static void out(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static void out(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    int r = vprintf(fmt, ap);
    va_end(ap);
    if (r < 0 || fflush(stdout) != 0) _exit(0); /* the reader is gone */
}

static void on_pin(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    int i = (int)(intptr_t)param;
    int v = value ? 1 : 0;
    if (v == level[i]) return; /* a PORTC write re-raises every pin: not an edge */
    level[i] = v;
    if (v) {
        rise[i] = avr->cycle;
    } else {
        double t_us = rise[i] * 1e6 / F_CPU;
        double w_us = (avr->cycle - rise[i]) * 1e6 / F_CPU;
        out("PULSE %d %.3f %.3f\n", i, t_us, w_us);
        move_servo(i, w_us);
    }
}

/* simavr's default sleep callback usleep()s the simulated sleep time, which pins the
 * simulation to real time; the pacing below does that job (and honours --speed). */
static void no_sleep(struct avr_t *a, avr_cycle_count_t howlong)
{
    (void)a;
    (void)howlong;
}

static void on_term(int sig)
{
    (void)sig;
    _exit(0);
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: %s FIRMWARE.elf [--fast | --speed K]\n", argv[0]);
        return 2;
    }
    int fast = 0;
    double speed = 1.0;
    for (int a = 2; a < argc; a++) {
        if (strcmp(argv[a], "--fast") == 0) fast = 1;
        else if (strcmp(argv[a], "--speed") == 0 && a + 1 < argc) speed = atof(argv[++a]);
        else if (strcmp(argv[a], "--no-feedback") == 0) feedback = 0;
        else {
            fprintf(stderr, "heliport_sim: unknown argument %s\n", argv[a]);
            return 2;
        }
    }
    if (!(speed > 0)) {
        fprintf(stderr, "heliport_sim: --speed must be > 0\n");
        return 2;
    }
    prctl(PR_SET_PDEATHSIG, SIGTERM);
    signal(SIGTERM, on_term);
    signal(SIGINT, on_term);
    signal(SIGPIPE, on_term);

    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(argv[1], &fw) != 0) {
        fprintf(stderr, "heliport_sim: cannot read %s\n", argv[1]);
        return 2;
    }
    avr = avr_make_mcu_by_name("atmega8");
    if (!avr) {
        fprintf(stderr, "heliport_sim: simavr has no atmega8 core\n");
        return 2;
    }
    avr_init(avr);
    avr->frequency = F_CPU; /* the ELF carries no mmcu section */
    avr->avcc = avr->aref = 5000; /* mV */
    avr_load_firmware(avr, &fw);
    avr->sleep = no_sleep;

    const char *port = open_pty();
    if (!port) {
        fprintf(stderr, "heliport_sim: cannot open a pseudo-terminal\n");
        return 2;
    }
    uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            on_uart_out, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                            on_xon, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                            on_xoff, NULL);
    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(AVR_UART_FLAG_POLL_SLEEP | AVR_UART_FLAG_STDIO);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);

    for (int i = 0; i < N_SERVO; i++) {
        avr_irq_t *irq = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 4 + i);
        avr_irq_register_notify(irq, on_pin, (void *)(intptr_t)i);
        feed_adc(i);
    }
    out("PORT %s\n", port);

    struct timespec t0, now;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    avr_cycle_count_t checked = 0;
    for (;;) {
        int state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) {
            fprintf(stderr, "heliport_sim: firmware stopped (state %d)\n", state);
            _exit(1);
        }
        /* every simulated millisecond: the mechanics' commands; pace to the wall clock */
        if (avr->cycle - checked >= F_CPU / 1000) {
            checked = avr->cycle;
            read_commands();
            pump_pty();
            if (fast) continue;
            clock_gettime(CLOCK_MONOTONIC, &now);
            double wall = speed * ((now.tv_sec - t0.tv_sec) + (now.tv_nsec - t0.tv_nsec) * 1e-9);
            double sim = (double)avr->cycle / F_CPU;
            if (sim > wall + 0.001) { /* never more than 1 ms ahead */
                double d = (sim - wall) / speed;
                struct timespec ts = {(time_t)d, (long)((d - (time_t)d) * 1e9)};
                nanosleep(&ts, NULL);
            }
        }
    }
}
