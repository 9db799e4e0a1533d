/* Test leg (ATmega8): SPI slave, three servo pulses, pots, foot switch. */
#include <avr/interrupt.h>
#include <avr/io.h>

#include "avr_mcu_section.h"
#include "testfw.h"

AVR_MCU(F_CPU, "atmega8");
AVR_MCU_VOLTAGES(5000, 5000, 5000);

static volatile uint8_t rxb[TF_XFER], txb[TF_XFER];
static volatile uint8_t idx, done;
static volatile uint8_t blocked;
static volatile uint16_t w1 = 0, w2 = 0;
static volatile uint8_t phase;
static uint8_t have_refs;

ISR(SPI_STC_vect)
{
	uint8_t i = idx;

	if (i < TF_XFER) {
		rxb[i] = SPDR;
		idx = ++i;
		SPDR = i < TF_XFER ? txb[i] : 0;
		if (i == TF_XFER)
			done = 1;
	}
}

ISR(INT0_vect)
{
	blocked = 1;
}

/* Timer1 at TOP (mode 14): software pulses PD5 then PD6. */
ISR(TIMER1_OVF_vect)
{
	if (w1) {
		PORTD |= (1 << PD5);
		OCR1B = w1;
		phase = 0;
	} else if (w2) {
		PORTD |= (1 << PD6);
		OCR1B = w2;
		phase = 1;
	}
}

ISR(TIMER1_COMPB_vect)
{
	if (phase == 0) {
		PORTD &= (uint8_t)~(1 << PD5);
		if (w2) {
			PORTD |= (1 << PD6);
			OCR1B = w1 + w2;
		}
		phase = 1;
	} else {
		PORTD &= (uint8_t)~(1 << PD6);
		phase = 2;
	}
}

static uint16_t adc(uint8_t ch)
{
	ADMUX = (uint8_t)((1 << REFS0) | ch);
	ADCSRA |= (1 << ADSC);
	while (ADCSRA & (1 << ADSC))
		;
	return ADC;
}

int main(void)
{
	uint16_t pot[3] = { 0, 0, 0 };
	uint8_t ch = 0;

	DDRB = (1 << PB1) | (1 << PB4);		/* OC1A, MISO */
	DDRD = (1 << PD5) | (1 << PD6);
	PORTD = (1 << PD2);			/* foot switch pull-up */
	SPCR = (1 << SPE) | (1 << SPIE);	/* slave */
	ADCSRA = (1 << ADEN) | 6;
	/* Fast PWM, TOP = ICR1 (mode 14), clk/8 = 1 MHz, OC1A
	 * non-inverting. */
	ICR1 = 19999;
	OCR1A = 0;
	TCCR1A = (1 << COM1A1) | (1 << WGM11);
	TCCR1B = (1 << WGM13) | (1 << WGM12) | (1 << CS11);
	TIMSK = (1 << TOIE1) | (1 << OCIE1B);
	MCUCR = (1 << ISC01);			/* INT0 on falling edge */
	GICR = (1 << INT0);
	sei();
	for (;;) {
		uint8_t st;

		if (PINB & (1 << PB2)) {	/* deselected: re-arm */
			if (done) {
				done = 0;
				if (rxb[0] == 'W' && !blocked) {
					OCR1A = rxb[1] | (rxb[2] << 8);
					w1 = rxb[3] | (rxb[4] << 8);
					w2 = rxb[5] | (rxb[6] << 8);
					have_refs = 1;
				} else if (rxb[0] == 'C') {
					blocked = 0;
				}
			}
			pot[ch] = adc(ch);
			ch = ch == 2 ? 0 : ch + 1;
			st = (uint8_t)((PIND & (1 << PD2)) ? 0 : TF_ST_FOOT);
			if (blocked)
				st |= TF_ST_BLOCKED;
			if (have_refs)
				st |= TF_ST_REFS;
			cli();
			if (PINB & (1 << PB2)) {
				txb[0] = st;
				for (uint8_t i = 0; i < 3; i++) {
					txb[1 + 2 * i] = (uint8_t)pot[i];
					txb[2 + 2 * i] =
						(uint8_t)(pot[i] >> 8);
				}
				txb[7] = 0;
				idx = 0;
				SPDR = txb[0];
			}
			sei();
		}
	}
}
