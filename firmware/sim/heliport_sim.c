/*
 * Run the heliport firmware on a simulated ATmega8 (simavr 1.6), paced to real time.
 *
 *   heliport_sim FIRMWARE.elf [--fast | --speed K]
 *
 * stdout, one line each:
 *   PORT /dev/pts/N            first line: UART0 on this pseudo-terminal
 *   PULSE servo t_us width_us  every servo pulse, t_us = simulated time of its rising edge
 *
 * Dies with its parent (PR_SET_PDEATHSIG) and on a closed stdout (EPIPE), so a test that
 * fails leaves nothing behind.  --fast runs flat out instead of at real time; --speed K
 * paces the simulation to K times real time (the firmware's own timeouts scale with it).
 * Traps worked around (docs/heliport.md): the UART's poll-sleep flag is
 * cleared; repeated same-level pin notifications (any PORTC write re-raises every pin) are
 * ignored; exit with _exit (uart_pty_stop hangs with a signal handler); simavr's own
 * real-time sleep is replaced by this pacing.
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

#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "uart_pty.h"

#define N_SERVO 4
#define F_CPU 8000000UL

static avr_t *avr;
static uart_pty_t pty;
static int level[N_SERVO];
static avr_cycle_count_t rise[N_SERVO];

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
    int fast = argc > 2 && strcmp(argv[2], "--fast") == 0;
    double speed = 1.0;
    if (argc > 3 && strcmp(argv[2], "--speed") == 0) speed = atof(argv[3]);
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
    avr_load_firmware(avr, &fw);
    avr->sleep = no_sleep;

    uart_pty_init(avr, &pty);
    uart_pty_connect(&pty, '0');
    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(AVR_UART_FLAG_POLL_SLEEP | AVR_UART_FLAG_STDIO);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);

    for (int i = 0; i < N_SERVO; i++) {
        avr_irq_t *irq = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('C'), i);
        avr_irq_register_notify(irq, on_pin, (void *)(intptr_t)i);
    }
    out("PORT %s\n", pty.port[0].slavename);

    struct timespec t0, now;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    avr_cycle_count_t checked = 0;
    for (;;) {
        int state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) {
            fprintf(stderr, "heliport_sim: firmware stopped (state %d)\n", state);
            _exit(1);
        }
        if (fast) continue;
        /* pace: never run ahead of the wall clock by more than 1 ms */
        if (avr->cycle - checked >= F_CPU / 1000) { /* every simulated millisecond */
            checked = avr->cycle;
            clock_gettime(CLOCK_MONOTONIC, &now);
            double wall = speed * ((now.tv_sec - t0.tv_sec) + (now.tv_nsec - t0.tv_nsec) * 1e-9);
            double sim = (double)avr->cycle / F_CPU;
            if (sim > wall + 0.001) {
                double d = (sim - wall) / speed;
                struct timespec ts = {(time_t)d, (long)((d - (time_t)d) * 1e9)};
                nanosleep(&ts, NULL);
            }
        }
    }
}
