/*
 * Heliport firmware for the ATmega8 (thesis Sect. 5.2): four centring flaps on model servos,
 * driven over a 9600 bps 8N1 serial line by the robot's computer.
 *
 * Clock: internal RC oscillator, 8 MHz.  Servos on PC0..PC3 (flaps 1..4: front, left, back,
 * right; flaps 1 and 2 form one corner, 3 and 4 the opposite one).  Timer1 in CTC mode with
 * a 1 us tick generates the pulses in its compare interrupt, each servo in its own 5 ms slot
 * of the 20 ms frame (50 Hz per servo); PORTC carries no hardware PWM pin.
 *
 * Protocol (host -> heliport, one ASCII letter; thesis Sect. 5.2.3):
 *   S            -> one letter: C all closed, O all open, I all at the commanded positions,
 *                   B some flap moving (or a sequence running)
 *   P            -> four bytes, flap positions 0 (open) .. 255 (closed):
 *                   p = round(17/120 wp - 85), wp the pulse width in us
 *   O            open all flaps at constant speed; aborts a closing (an integrator opens the
 *                pad to let the drone go: opening always wins)
 *   C            close: from state O by the Fig. 21 sequence, from state I (or while moving
 *                to commanded positions) at constant speed; ignored while opening and when
 *                already closed
 *   I a b c d    move the flaps smoothly to positions a..d (0..255):
 *                wp = round(120/17 x + 600); the four bytes must follow within 100 ms
 *   D            detach: no more pulses (the servos go limp and save energy, as the thesis's
 *                conclusion proposes); positions and status are kept; O, C or I re-attach
 *   M m          centering mode for the next C from state O: m = 0 the Fig. 21 sequence
 *                (default), m = 1 our improved sequence (larger working space at 20-30 deg
 *                of yaw); the byte must follow within 100 ms, other values are ignored
 * Anything else is ignored.  On power-up the Fig. 21 sequence runs, even if the flaps were
 * closed.  No pulse is ever shorter than 600 us or longer than 2400 us.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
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
#define EDGE_TICK 8u       /* us after a match: longer than the worst interrupt latency */

/* ---- servo pulses (Timer1 compare ISR) -------------------------------------------------- */
static uint16_t width[N_SERVO];           /* us, used by the ISR */
static volatile uint16_t next_width[N_SERVO]; /* us, written by the main loop */
static volatile uint8_t width_ready;     /* main -> ISR: next_width is complete */
static volatile uint8_t attached = 1;
static volatile uint8_t frame_tick;      /* set once every 20 ms frame */
static uint16_t slot_used;
static uint8_t seg;                      /* 2i: pulse i high, 2i+1: rest of slot i */
static uint8_t next_port;                /* PORTC level of the segment the next match starts */

/* Each servo has its own 5 ms slot of the 20 ms frame: its pulse, then the rest of the slot.
 * (Back-to-back pulses separated by short gaps come out a few us short on simavr 1.6; with
 * a long gap before every pulse they are exact to the cycle.) */
ISR(TIMER1_COMPA_vect)
{
    /* Both edges of a pulse are written at the same timer count after their match (TCNT1
     * restarts at 0 on every match in CTC mode), whatever the interrupt latency was; the
     * polling loop leaves at most 5 cycles (0.6 us) of jitter on an edge. */
    while (TCNT1 < EDGE_TICK)
        ;
    PORTC = next_port;
    uint8_t i = seg >> 1;
    if ((seg & 1) == 0) {
        uint16_t w = width[i];
        if (w < WP_MIN) w = WP_MIN;
        if (w > WP_MAX) w = WP_MAX;
        OCR1A = w - 1;
        next_port = 0;
        slot_used = w;
    } else {
        OCR1A = SLOT_US - slot_used - 1;
        uint8_t j = (uint8_t)((i + 1) % N_SERVO);
        next_port = attached ? (uint8_t)(1u << j) : 0;
        if (j == 0) {
            frame_tick = 1;
            if (width_ready) { /* take the new widths between two frames: no cli() in main */
                for (uint8_t k = 0; k < N_SERVO; k++) width[k] = next_width[k];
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
        ;
    UDR = c;
}

/* ---- flap motion ------------------------------------------------------------------------ */
static uint16_t pos[N_SERVO];    /* us, current pulse width */
static uint16_t target[N_SERVO]; /* us */

enum { IDLE, OPENING, CLOSING, MOVING, SEQUENCE };
static uint8_t mode = IDLE;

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
}

static uint8_t status(void)
{
    uint8_t open = 1, closed = 1;
    if (mode != IDLE || !at_targets()) return 'B';
    for (uint8_t i = 0; i < N_SERVO; i++) {
        if (pos[i] != WP_MIN) open = 0;
        if (pos[i] != WP_MAX) closed = 0;
    }
    return closed ? 'C' : open ? 'O' : 'I';
}

/* ---- command parser ----------------------------------------------------------------------- */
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
    case 'O':
        set_targets(WP_MIN, WP_MIN, WP_MIN, WP_MIN);
        mode = OPENING;
        attached = 1;
        break;
    case 'C':
        if (mode == OPENING) break;            /* thesis: ignored while opening */
        if (mode == SEQUENCE || mode == CLOSING) break; /* already closing */
        if (status() == 'C') break;            /* already closed */
        attached = 1;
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
    DDRC = 0x0F;
    PORTC = 0;
    /* USART 9600 8N1: UCSRC (URSEL set) before UBRRH, then UBRRL. */
    UCSRC = (1 << URSEL) | (1 << UCSZ1) | (1 << UCSZ0);
    UBRRH = (uint8_t)(UBRR_VALUE >> 8);
    UBRRL = (uint8_t)UBRR_VALUE;
    UCSRB = (1 << RXEN) | (1 << TXEN) | (1 << RXCIE);
    /* Timer1: CTC (WGM12), prescaler 8 -> 1 us ticks at 8 MHz. */
    for (uint8_t i = 0; i < N_SERVO; i++) pos[i] = width[i] = next_width[i] = WP_MIN;
    OCR1A = 100;
    next_port = 1;
    TCCR1A = 0;
    TCCR1B = (1 << WGM12) | (1 << CS11);
    TIMSK = (1 << OCIE1A);
    /* Power-up: run the Fig. 21 sequence even if the flaps are already closed (thesis). */
    start_sequence();
    set_sleep_mode(SLEEP_MODE_IDLE);
    sei();
    for (;;) {
        int c;
        while ((c = rx_get()) >= 0) handle((uint8_t)c);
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
