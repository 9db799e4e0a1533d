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

static ll_slave_t slave;
static servo_t servo;
static volatile uint8_t next_port;	/* PORTD servo bits, next event */
static uint16_t last_tcnt;
static uint16_t acc_us;
static uint16_t ms_now;

void hal_init(void)
{
	wdt_enable(WDTO_60MS);
	servo_init(&servo);

	DDRB = (1 << PB4);
	SPCR = (1 << SPE) | (1 << SPIE);	/* slave, mode 0 */

	PORTD = (1 << PD2);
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
}

ISR(TIMER1_COMPA_vect)
{
	uint8_t pins;

	/* The edge first, at a fixed latency after the match; then let the
	 * SPI interrupt in while the next event is computed, so the slave
	 * never waits for the schedule arithmetic. */
	PORTD = (uint8_t)((PORTD & (uint8_t)~SERVO_MASK) | next_port);
	sei();
	OCR1A = (uint16_t)(OCR1A + servo_step(&servo, &pins));
	next_port = (uint8_t)(pins << SERVO_SHIFT);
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

void hal_wdt_kick(void)
{
	wdt_reset();
}

void hal_adc_start(uint8_t channel)
{
	ADMUX = (uint8_t)((1 << REFS0) | (channel & 0x07));
	ADCSRA |= (1 << ADSC);
}

uint8_t hal_adc_busy(void)
{
	return (ADCSRA & (1 << ADSC)) != 0;
}

uint16_t hal_adc_value(void)
{
	return ADC;
}

uint8_t hal_slave_take(uint8_t *rx, uint8_t max)
{
	uint8_t n = 0, i;

	if (!(PINB & (1 << PB2)))
		return 0;	/* still selected */
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
		n = slave.idx;
		for (i = 0; i < n && i < max && i < LL_SIZE; i++)
			rx[i] = slave.rx[i];
		slave.idx = 0;
	}
	return n;
}

uint8_t hal_slave_set_reply(const uint8_t *tx, uint8_t n)
{
	uint8_t i, ok = 0;

	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
		if ((PINB & (1 << PB2)) && slave.idx == 0) {
			for (i = 0; i < n && i < LL_SIZE; i++)
				slave.tx[i] = tx[i];
			SPDR = slave.tx[0];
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
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
		servo_set(&servo, width_us);
	}
}
