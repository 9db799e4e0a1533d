/* ATmega8 HAL: SPI slave, software servo pulses on Timer1, ADC, switch. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>
#include <util/atomic.h>
#include "hal.h"
#include "leg_link.h"
#include "servo.h"

/* Pins: SPI slave PB2 SS, PB3 MOSI, PB4 MISO, PB5 SCK; servos PD5, PD6,
 * PD7; foot switch PD2 to ground (internal pull-up, low = closed);
 * potentiometers ADC0..ADC2 (PC0..PC2). */
#define SERVO_SHIFT 5
#define SERVO_MASK (0x07u << SERVO_SHIFT)
#define PORTD_IDLE (1u << PD2)		/* the foot switch pull-up */

static ll_slave_t slave;
static servo_t servo;
static volatile uint8_t next_portd;	/* all of PORTD at the next event */
static uint16_t last_tcnt;
static uint16_t acc_us;
static uint16_t ms_now;

void hal_init(void)
{
	wdt_enable(WDTO_60MS);
	servo_init(&servo);

	DDRB = (1 << PB4);
	SPCR = (1 << SPE) | (1 << SPIE);	/* slave, mode 0 */

	next_portd = PORTD_IDLE;
	PORTD = PORTD_IDLE;
	DDRD = SERVO_MASK;

	/* Timer1 free-running at 1 MHz, normal mode; compare A schedules
	 * the servo edges (see servo.h), TCNT1 also makes the ms clock. */
	TCCR1A = 0;
	TCCR1B = (1 << CS11);
	OCR1A = (uint16_t)(TCNT1 + 100u);
	TIMSK |= (1 << OCIE1A);

	ADCSRA = (1 << ADEN) | (1 << ADPS2) | (1 << ADPS1);
	sei();
}

ISR(SPI_STC_vect)
{
	SPDR = ll_slave_byte(&slave, SPDR);
	/* The reload is done: let a servo edge in before the epilogue (it
	 * would otherwise wait out the whole handler, ~8 us). */
	sei();
}

/* The rest of the compare interrupt, with interrupts enabled. */
void servo_isr_tail(void) __attribute__((used));
void servo_isr_tail(void)
{
	uint8_t pins;

	OCR1A = (uint16_t)(OCR1A + servo_step(&servo, &pins));
	next_portd = (uint8_t)(PORTD_IDLE | pins << SERVO_SHIFT);
}

/*
 * Naked on purpose: a plain C handler saves 16 registers before its first
 * statement, keeping interrupts off for ~7 us, and the SPI interrupt must
 * reload SPDR within LL_GAP_US of each byte. Here the edge is written 14
 * cycles after the vector (the same for every edge, so widths are exact),
 * interrupts go back on, and only then are registers saved for the C
 * part. The main loop never writes PORTD, so the whole port is written.
 */
ISR(TIMER1_COMPA_vect, ISR_NAKED)
{
	__asm__ __volatile__(
		"push r24"			"\n\t"
		"in r24, __SREG__"		"\n\t"
		"push r24"			"\n\t"
		"lds r24, next_portd"		"\n\t"
		"out %[portd], r24"		"\n\t"
		"sei"				"\n\t"
		"push r0"			"\n\t"
		"push r1"			"\n\t"
		"clr r1"			"\n\t"
		"push r18"			"\n\t"
		"push r19"			"\n\t"
		"push r20"			"\n\t"
		"push r21"			"\n\t"
		"push r22"			"\n\t"
		"push r23"			"\n\t"
		"push r25"			"\n\t"
		"push r26"			"\n\t"
		"push r27"			"\n\t"
		"push r30"			"\n\t"
		"push r31"			"\n\t"
		"rcall servo_isr_tail"		"\n\t"
		"pop r31"			"\n\t"
		"pop r30"			"\n\t"
		"pop r27"			"\n\t"
		"pop r26"			"\n\t"
		"pop r25"			"\n\t"
		"pop r23"			"\n\t"
		"pop r22"			"\n\t"
		"pop r21"			"\n\t"
		"pop r20"			"\n\t"
		"pop r19"			"\n\t"
		"pop r18"			"\n\t"
		"pop r1"			"\n\t"
		"pop r0"			"\n\t"
		"pop r24"			"\n\t"
		"out __SREG__, r24"		"\n\t"
		"pop r24"			"\n\t"
		"reti"				"\n\t"
		:: [portd] "I" (_SFR_IO_ADDR(PORTD)));
}

uint16_t hal_millis(void)
{
	uint16_t t;

	/* TCNT1 reads share the TEMP register with the ISR's OCR1A write. */
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
		t = TCNT1;
	}
	acc_us = (uint16_t)(acc_us + (uint16_t)(t - last_tcnt));
	last_tcnt = t;
	while (acc_us >= 1000u) {
		acc_us = (uint16_t)(acc_us - 1000u);
		ms_now++;
	}
	return ms_now;
}

/* Selected, or a received byte whose interrupt has not run yet: the
 * select window is not over for the main loop. The master deselects right
 * after its last byte, so SS can be high before the leg has stored that
 * byte (its interrupt delayed by another one, or by a critical section). */
static uint8_t slave_busy(void)
{
	return !(PINB & (1 << PB2)) || (SPSR & (1 << SPIF));
}

uint8_t hal_slave_take(uint8_t *rx, uint8_t max)
{
	uint8_t n, i, ok = 0;

	/* Copy outside any critical section (every cli in the main loop
	 * can delay a servo edge by as much), then claim the transfer only
	 * if no new window started meanwhile; else it is dropped whole. */
	n = slave.idx;
	if (n == 0 || slave_busy())
		return 0;
	for (i = 0; i < n && i < max && i < LL_SIZE; i++)
		rx[i] = slave.rx[i];
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
		if (slave.idx == n && !slave_busy()) {
			slave.idx = 0;
			ok = 1;
		}
	}
	return ok ? n : 0;
}

uint8_t hal_slave_set_reply(const uint8_t *tx, uint8_t n)
{
	uint8_t i, ok = 0, next = (uint8_t)!slave.cur;

	if (slave_busy())
		return 0;
	for (i = 0; i < n && i < LL_SIZE; i++)
		slave.tx[next][i] = tx[i];	/* not the one in use */
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
		if (!slave_busy() && slave.idx == 0) {
			/* SPDR a few cycles after seeing SS high: a select can
			 * follow at any moment (the master leaves LL_SELECT_US
			 * before its first clock). */
			SPDR = slave.tx[next][0];
			slave.cur = next;
			ok = 1;
		}
	}
	return ok;
}

uint8_t hal_foot_closed(void)
{
	return !(PIND & (1 << PD2));
}

void hal_servo_set(const uint16_t width_us[3])
{
	/* No critical section: see servo_set() and servo.h. */
	servo_set(&servo, width_us);
}
