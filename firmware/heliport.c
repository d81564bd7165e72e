/*
 * Heliport firmware for the ATmega8 (thesis Sect. 5.2): four centring flaps on model servos,
 * driven over a 9600 bps 8N1 serial line by the robot's computer.
 *
 * Board revision B (beyond the thesis): the servo signals leave PC0..PC3 for PD4..PD7 (flaps
 * 1..4: front, left, back, right; flaps 1 and 2 form one corner, 3 and 4 the opposite one),
 * and each servo's potentiometer wiper goes to ADC0..ADC3 (PC0..PC3, AVCC reference): the
 * firmware measures where the flaps are, not only where it sent them.
 *
 * Clock: internal RC oscillator, 8 MHz.  Timer1 in CTC mode at clk/1 generates the pulses in
 * its compare interrupt, each servo in its own 5 ms slot of the 20 ms frame (50 Hz per servo).
 * Every edge leaves exactly EDGE_CYCLES + 12 cycles after its compare match (a polling loop,
 * then a pad of the 0..3 cycles it lagged), so a pulse is exact to the cycle (0.125 us) as
 * long as the interrupt is entered within EDGE_CYCLES of its match.  The only other interrupt
 * is the UART receive; the worst case -- a receive interrupt that has just begun, the main
 * loop's short cli section, both prologues -- is ~110 cycles (tests/test_heliport_firmware.py
 * counts it from the disassembly), so EDGE_CYCLES = 200 bounds it with margin.
 *
 * Protocol (host -> heliport, one ASCII letter; thesis Sect. 5.2.3):
 *   S            -> one letter: C all closed, O all open, I all at the commanded positions,
 *                   B some flap moving (or a sequence running, or positions unknown)
 *   P            -> four bytes, flap positions 0 (open) .. 255 (closed):
 *                   p = round(17/120 wp - 85), wp the commanded pulse width in us
 *   O            open all flaps at constant speed; aborts a closing (an integrator opens the
 *                pad to let the drone go: opening always wins)
 *   C            close: from state O by the Fig. 21 sequence, from state I (or while moving
 *                to commanded positions) at constant speed; ignored while opening and when
 *                already closed
 *   I a b c d    move the flaps smoothly to positions a..d (0..255):
 *                wp = round(120/17 x + 600); the four bytes must follow within 100 ms
 * Ours (not in the thesis):
 *   D            detach: no more pulses (the servos go limp and save energy, as the thesis's
 *                conclusion proposes); positions and status are kept; O, C or I re-attach
 *   M m          centering mode for the next C from state O: m = 0 the Fig. 21 sequence
 *                (default), m = 1 our improved sequence (larger working space at 20-30 deg
 *                of yaw); the byte must follow within 100 ms, other values are ignored
 *   F            framed status, 8 bytes: 0xA5, status, four positions, flags, CRC-8 (poly
 *                0x07, init 0, over the six bytes after 0xA5).  status: J when a flap is
 *                stalled short of its target (a jam), B while a measured flap is more than
 *                JAM_TOL_US from where it was sent, else the S letter; positions: measured
 *                (the potentiometers) when the feedback is valid, else commanded; flags: bit 0
 *                feedback valid (every wiper inside its calibrated band), bit 1 attached,
 *                bits 4..7 the stalled flaps.  A desynchronised reply fails its CRC.
 * Anything else is ignored.  On power-up the Fig. 21 sequence runs, even if the flaps were
 * closed.  After a watchdog reset (500 ms without the main loop) it does not: the flaps hold
 * where the potentiometers say they are (detached, status B, if there is no feedback), so a
 * reset never closes the flaps on a drone.  No pulse is ever shorter than 600 us or longer
 * than 2400 us.  Fuses (make fuses): internal 8 MHz RC, brown-out detection at 4.0 V (a
 * servo stall sagging the 5 V supply resets the MCU cleanly instead of corrupting it).
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <stdint.h>

#define BAUD 9600UL
#define UBRR_VALUE ((F_CPU / (16UL * BAUD)) - 1)
#define N_SERVO 4
#define WP_MIN 600u  /* us, flap open */
#define WP_MAX 2400u /* us, flap closed */
#define FRAME_US 20000u
#define SLOT_US (FRAME_US / N_SERVO) /* 5 ms per servo */
#define STEP_US 36u       /* per 20 ms frame: a full swing (1800 us) takes 1 s */
#define I_TIMEOUT_FRAMES 5 /* 100 ms for the four bytes of an I command */
#define EDGE_CYCLES 200u   /* after a match, before its edge: > the worst interrupt latency;
                              a multiple of 4 (the pad below reads the lag from its 2 bits) */
#define CYCLES_PER_US 8u
#define SERVO_SHIFT 4      /* servo i on PD(4 + i) */
/* potentiometer feedback: ADC counts at 600 us (0.5 V) and 2400 us (4.5 V), AVCC = 5 V */
#define ADC_OPEN 102
#define ADC_CLOSED 921
#define ADC_MARGIN 40      /* counts outside the band: no (valid) feedback */
#define JAM_TOL_US 60u     /* measured - commanded beyond this, settled ... */
#define JAM_FRAMES 25      /* ... for 0.5 s: the flap is stalled (a jam) */

/* ---- servo pulses (Timer1 compare ISR) -------------------------------------------------- */
static uint16_t width[N_SERVO];           /* us, used by the ISR */
static volatile uint16_t next_width[N_SERVO]; /* us, written by the main loop */
static volatile uint8_t width_ready;     /* main -> ISR: next_width is complete */
static volatile uint8_t attached = 1;
static volatile uint8_t frame_tick;      /* set once every 20 ms frame */
static uint16_t slot_used;
static uint8_t seg;                      /* 2i: pulse i high, 2i+1: rest of slot i */
static uint8_t next_port;                /* PORTD level of the segment the next match starts */

/* Each servo has its own 5 ms slot of the 20 ms frame: its pulse, then the rest of the slot.
 * (Back-to-back pulses separated by short gaps come out a few us short on simavr 1.6; with
 * a long gap before every pulse they are exact to the cycle.) */
ISR(TIMER1_COMPA_vect)
{
    uint8_t out = next_port, k;
    /* TCNT1 counts CPU cycles since the match (CTC restarts it).  Poll it (a 4-cycle loop) up
     * to EDGE_CYCLES, then pad 3 - lag cycles (the low bits of the sample: EDGE_CYCLES is a
     * multiple of 4) so that the port is written at EDGE_CYCLES + 12, whatever the latency. */
    __asm__ __volatile__(
        "1: in   %[k], %[tcnt]   \n\t"
        "   cpi  %[k], %[edge]   \n\t"
        "   brlo 1b              \n\t"
        "   com  %[k]            \n\t"
        "   sbrc %[k], 0         \n\t"
        "   rjmp .+0             \n\t"
        "   sbrc %[k], 1         \n\t"
        "   rjmp .+0             \n\t"
        "   sbrc %[k], 1         \n\t"
        "   rjmp .+0             \n\t"
        "   out  %[port], %[out] \n\t"
        : [k] "=&d"(k)
        : [tcnt] "I"(_SFR_IO_ADDR(TCNT1L)), [edge] "M"(EDGE_CYCLES),
          [port] "I"(_SFR_IO_ADDR(PORTD)), [out] "r"(out));
    uint8_t i = seg >> 1;
    if ((seg & 1) == 0) {
        uint16_t w = width[i];
        if (w < WP_MIN) w = WP_MIN;
        if (w > WP_MAX) w = WP_MAX;
        OCR1A = w * CYCLES_PER_US - 1;
        next_port = 0;
        slot_used = w;
    } else {
        OCR1A = (SLOT_US - slot_used) * CYCLES_PER_US - 1;
        uint8_t j = (uint8_t)((i + 1) % N_SERVO);
        next_port = attached ? (uint8_t)(1u << (SERVO_SHIFT + j)) : 0;
        if (j == 0) {
            frame_tick = 1;
            if (width_ready) { /* take the new widths between two frames: no cli() in main */
                for (uint8_t k2 = 0; k2 < N_SERVO; k2++) width[k2] = next_width[k2];
                width_ready = 0;
            }
        }
    }
    seg = (uint8_t)((seg + 1) % (2 * N_SERVO));
}

/* ---- serial ----------------------------------------------------------------------------- */
static volatile uint8_t rx_buf[32];
static volatile uint8_t rx_head, rx_tail;

ISR(USART_RXC_vect)
{
    uint8_t c = UDR;
    uint8_t next = (uint8_t)((rx_head + 1) & 31);
    if (next != rx_tail) {
        rx_buf[rx_head] = c;
        rx_head = next;
    }
}

static int rx_get(void) /* single producer (ISR), single consumer: no lock needed */
{
    if (rx_tail == rx_head) return -1;
    int c = rx_buf[rx_tail];
    rx_tail = (uint8_t)((rx_tail + 1) & 31);
    return c;
}

static void tx(uint8_t c)
{
    while (!(UCSRA & (1 << UDRE)))
        wdt_reset(); /* a long reply is progress, not a hang */
    UDR = c;
}

/* ---- flap motion ------------------------------------------------------------------------ */
static uint16_t pos[N_SERVO];    /* us, current pulse width */
static uint16_t target[N_SERVO]; /* us */

enum { IDLE, OPENING, CLOSING, MOVING, SEQUENCE };
static uint8_t mode = IDLE;
static uint8_t unknown;  /* after a watchdog reset without feedback: positions not known */

/* ---- potentiometer feedback (ADC0..ADC3, polled: no interrupt to delay the pulses) ------ */
static uint16_t adc[N_SERVO];   /* counts, the last conversion of each wiper */
static uint8_t adc_ch;
static uint8_t adc_rounds;      /* complete passes over the four channels (saturates) */
static uint8_t stall[N_SERVO];  /* settled frames with the flap away from its command */

static void adc_start(void)
{
    ADMUX = (uint8_t)((1 << REFS0) | adc_ch); /* AVCC reference, channel adc_ch */
    ADCSRA |= (1 << ADSC);
}

static void adc_poll(void) /* main loop: take a finished conversion, start the next */
{
    if (ADCSRA & (1 << ADSC)) return;
    adc[adc_ch] = ADCW;
    adc_ch = (uint8_t)((adc_ch + 1) % N_SERVO);
    if (adc_ch == 0 && adc_rounds < 255) adc_rounds++;
    adc_start();
}

static uint8_t feedback_ok(void)
{
    if (adc_rounds < 2) return 0;
    for (uint8_t i = 0; i < N_SERVO; i++)
        if (adc[i] + ADC_MARGIN < ADC_OPEN || adc[i] > ADC_CLOSED + ADC_MARGIN) return 0;
    return 1;
}

static uint16_t measured_wp(uint8_t i) /* us: the wiper's reading as a pulse width */
{
    int32_t a = (int32_t)adc[i] - ADC_OPEN;
    int32_t wp = WP_MIN + (a * (int32_t)(WP_MAX - WP_MIN) + (ADC_CLOSED - ADC_OPEN) / 2) /
                              (ADC_CLOSED - ADC_OPEN);
    return wp < (int32_t)WP_MIN ? WP_MIN : wp > (int32_t)WP_MAX ? WP_MAX : (uint16_t)wp;
}

static uint8_t jammed(void) /* bit i: flap i stalled short of its target */
{
    uint8_t m = 0;
    for (uint8_t i = 0; i < N_SERVO; i++)
        if (stall[i] >= JAM_FRAMES) m |= (uint8_t)(1u << i);
    return m;
}

/* Closing sequences, phase by phase, per flap: K closed, P open, X stays where it is. */
#define K 1
#define P 0
#define X 2
static const uint8_t seq_fig21[][N_SERVO] = { /* thesis Fig. 21 (mode 0) */
    {K, K, X, X}, /* the corner of flaps 1 and 2 closes */
    {P, P, K, K}, /* the opposite corner closes while the first opens */
    {K, K, K, K}, /* the first corner closes again */
};
static const uint8_t seq_improved[][N_SERVO] = { /* ours (mode 1): Fig. 21's corner */
    {K, K, X, X},                                 /* alternation twice, then all close; */
    {P, P, K, K},                                 /* the second pass turns a hull that  */
    {K, K, P, P},                                 /* is still misaligned (20-30 deg)    */
    {P, P, K, K},                                 /* into the corner before the final   */
    {K, K, K, K},                                 /* squeeze (heliport/study.py search) */
};
static const uint8_t (*const seq_table[])[N_SERVO] = {seq_fig21, seq_improved};
static const uint8_t seq_len[] = {sizeof seq_fig21 / N_SERVO, sizeof seq_improved / N_SERVO};
static uint8_t seq_mode;  /* 0: Fig. 21, 1: improved (command M) */
static uint8_t seq_phase;

static uint16_t x_to_wp(uint8_t x) { return (uint16_t)(WP_MIN + (120u * x + 8u) / 17u); }

static uint8_t wp_to_p(uint16_t wp)
{
    uint32_t v = (17ul * wp - 10200ul + 60ul) / 120ul; /* round(17/120 wp - 85) */
    return v > 255 ? 255 : (uint8_t)v;
}

static void set_targets(uint16_t a, uint16_t b, uint16_t c, uint16_t d)
{
    target[0] = a;
    target[1] = b;
    target[2] = c;
    target[3] = d;
}

static void phase_targets(void)
{
    const uint8_t *ph = seq_table[seq_mode][seq_phase];
    for (uint8_t i = 0; i < N_SERVO; i++)
        target[i] = ph[i] == X ? pos[i] : ph[i] == K ? WP_MAX : WP_MIN;
}

static void start_sequence(void)
{
    mode = SEQUENCE;
    seq_phase = 0;
    phase_targets();
}

static uint8_t at_targets(void)
{
    for (uint8_t i = 0; i < N_SERVO; i++)
        if (pos[i] != target[i]) return 0;
    return 1;
}

static void motion_step(void) /* every 20 ms */
{
    for (uint8_t i = 0; i < N_SERVO; i++) {
        uint16_t p = pos[i], t = target[i];
        if (p < t) p = (t - p > STEP_US) ? p + STEP_US : t;
        else if (p > t) p = (p - t > STEP_US) ? p - STEP_US : t;
        pos[i] = p;
    }
    if (at_targets()) {
        if (mode == SEQUENCE && seq_phase + 1 < seq_len[seq_mode]) {
            seq_phase++;
            phase_targets();
        } else {
            mode = IDLE;
        }
    }
    if (!width_ready) {
        for (uint8_t i = 0; i < N_SERVO; i++) next_width[i] = pos[i];
        width_ready = 1;
    }
    uint8_t fb = feedback_ok();
    for (uint8_t i = 0; i < N_SERVO; i++) {
        uint16_t m = measured_wp(i), c = pos[i];
        uint16_t off = m > c ? m - c : c - m;
        if (fb && attached && c == target[i] && off > JAM_TOL_US) {
            if (stall[i] < 255) stall[i]++;
        } else {
            stall[i] = 0;
        }
    }
}

static uint8_t status(void)
{
    uint8_t open = 1, closed = 1;
    if (mode != IDLE || !at_targets() || unknown) return 'B';
    for (uint8_t i = 0; i < N_SERVO; i++) {
        if (pos[i] != WP_MIN) open = 0;
        if (pos[i] != WP_MAX) closed = 0;
    }
    return closed ? 'C' : open ? 'O' : 'I';
}

/* ---- command parser ----------------------------------------------------------------------- */
static uint8_t crc8(uint8_t crc, uint8_t b) /* CRC-8, polynomial 0x07 */
{
    crc ^= b;
    for (uint8_t k = 0; k < 8; k++) crc = (uint8_t)(crc & 0x80 ? (crc << 1) ^ 0x07 : crc << 1);
    return crc;
}

static void framed_status(void)
{
    uint8_t fb = feedback_ok(), jam = jammed(), lag = 0;
    uint8_t frame[6];
    for (uint8_t i = 0; fb && i < N_SERVO; i++) {
        uint16_t m = measured_wp(i);
        if ((m > pos[i] ? m - pos[i] : pos[i] - m) > JAM_TOL_US) lag = 1;
    }
    frame[0] = jam ? 'J' : lag ? 'B' : status(); /* B: a flap not yet where it was sent */
    for (uint8_t i = 0; i < N_SERVO; i++) frame[1 + i] = wp_to_p(fb ? measured_wp(i) : pos[i]);
    frame[5] = (uint8_t)(fb | (attached ? 2 : 0) | (jam << 4));
    uint8_t crc = 0;
    tx(0xA5);
    for (uint8_t i = 0; i < 6; i++) {
        tx(frame[i]);
        crc = crc8(crc, frame[i]);
    }
    tx(crc);
}

static uint8_t i_bytes[N_SERVO];
static uint8_t m_wait;    /* an M command waits for its mode byte */
static uint8_t i_count;   /* 0: not in an I command; 1..5: waiting for byte i_count-1 */
static uint8_t i_frames;  /* frames since the I command started */

static void handle(uint8_t c)
{
    if (m_wait) {
        m_wait = 0;
        if (c < sizeof seq_len) seq_mode = c; /* other values: ignored */
        return;
    }
    if (i_count) {
        i_bytes[i_count - 1] = c;
        if (++i_count > N_SERVO) {
            i_count = 0;
            set_targets(x_to_wp(i_bytes[0]), x_to_wp(i_bytes[1]), x_to_wp(i_bytes[2]),
                        x_to_wp(i_bytes[3]));
            mode = MOVING;
            attached = 1;
            unknown = 0;
        }
        return;
    }
    switch (c) {
    case 'S':
        tx(status());
        break;
    case 'P':
        for (uint8_t i = 0; i < N_SERVO; i++) tx(wp_to_p(pos[i]));
        break;
    case 'F':
        framed_status();
        break;
    case 'O':
        set_targets(WP_MIN, WP_MIN, WP_MIN, WP_MIN);
        mode = OPENING;
        attached = 1;
        unknown = 0;
        break;
    case 'C':
        if (mode == OPENING) break;            /* thesis: ignored while opening */
        if (mode == SEQUENCE || mode == CLOSING) break; /* already closing */
        if (status() == 'C') break;            /* already closed */
        attached = 1;
        unknown = 0;
        if (status() == 'O') {
            start_sequence();                  /* Fig. 21 */
        } else {
            set_targets(WP_MAX, WP_MAX, WP_MAX, WP_MAX);
            mode = CLOSING;                    /* constant speed */
        }
        break;
    case 'I':
        i_count = 1;
        i_frames = 0;
        break;
    case 'D':
        attached = 0;
        break;
    case 'M':
        m_wait = 1;
        i_frames = 0;
        break;
    default:
        break; /* unknown bytes are ignored */
    }
}

int main(void)
{
    uint8_t watchdog_reset = MCUCSR & (1 << WDRF);
    MCUCSR = 0;
    wdt_enable(WDTO_500MS);
    DDRD = 0xF0;  /* PD4..PD7: servos (PD0, PD1: the USART) */
    PORTD = 0;
    /* USART 9600 8N1: UCSRC (URSEL set) before UBRRH, then UBRRL. */
    UCSRC = (1 << URSEL) | (1 << UCSZ1) | (1 << UCSZ0);
    UBRRH = (uint8_t)(UBRR_VALUE >> 8);
    UBRRL = (uint8_t)UBRR_VALUE;
    UCSRB = (1 << RXEN) | (1 << TXEN) | (1 << RXCIE);
    /* ADC: 125 kHz (clk/64), the wipers on ADC0..ADC3 (PC0..PC3, inputs, no pull-ups). */
    DDRC = 0;
    PORTC = 0;
    ADCSRA = (1 << ADEN) | (1 << ADPS2) | (1 << ADPS1);
    adc_start();
    for (uint8_t i = 0; i < N_SERVO; i++) pos[i] = width[i] = next_width[i] = WP_MIN;
    set_sleep_mode(SLEEP_MODE_IDLE);
    if (watchdog_reset) {
        /* The flaps may hold a drone: never close them now.  Read the wipers (two passes,
         * under 2 ms), hold the flaps there if the feedback is valid, else stay detached. */
        while (adc_rounds < 2) adc_poll();
        uint8_t fb = feedback_ok();
        for (uint8_t i = 0; i < N_SERVO; i++)
            pos[i] = target[i] = width[i] = next_width[i] = fb ? measured_wp(i) : WP_MIN;
        attached = fb;
        unknown = !fb;
        mode = IDLE;
    } else {
        /* Power-up: run the Fig. 21 sequence even if the flaps are already closed (thesis). */
        start_sequence();
    }
    /* Timer1: CTC (WGM12), clk/1: TCNT1 counts CPU cycles; the first match after 1 ms. */
    OCR1A = 1000u * CYCLES_PER_US - 1;
    next_port = attached ? (uint8_t)(1u << SERVO_SHIFT) : 0;
    TCCR1A = 0;
    TCCR1B = (1 << WGM12) | (1 << CS10);
    TIMSK = (1 << OCIE1A);
    sei();
    for (;;) {
        int c;
        wdt_reset();
        while ((c = rx_get()) >= 0) handle((uint8_t)c);
        adc_poll();
        if (frame_tick) {
            frame_tick = 0;
            if ((i_count || m_wait) && ++i_frames > I_TIMEOUT_FRAMES)
                i_count = m_wait = 0; /* I or M timed out */
            motion_step();
        }
        cli();
        if (rx_tail == rx_head && !frame_tick) {
            sleep_enable();
            sei();
            sleep_cpu();
            sleep_disable();
        }
        sei();
    }
}
