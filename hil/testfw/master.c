/* Test master (ATmega128): UART0 commands relayed to six SPI slaves. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/delay.h>

#include "avr_mcu_section.h"
#include "testfw.h"

AVR_MCU(F_CPU, "atmega128");
AVR_MCU_VOLTAGES(5000, 5000, 5000);

static volatile uint8_t rx[64];
static volatile uint8_t rx_head, rx_tail;
static uint8_t reply[6][TF_XFER];

ISR(USART0_RX_vect)
{
	uint8_t c = UDR0;
	uint8_t n = (uint8_t)((rx_head + 1) & 63);

	if (n != rx_tail) {
		rx[rx_head] = c;
		rx_head = n;
	}
}

static uint8_t getc_wait(void)
{
	uint8_t c;

	while (rx_head == rx_tail)
		;
	c = rx[rx_tail];
	rx_tail = (uint8_t)((rx_tail + 1) & 63);
	return c;
}

static void putc_wait(uint8_t c)
{
	while (!(UCSR0A & (1 << UDRE0)))
		;
	UDR0 = c;
}

static uint8_t spi(uint8_t out)
{
	SPDR = out;
	while (!(SPSR & (1 << SPIF)))
		;
	out = SPDR;
	_delay_us(20);
	return out;
}

static void xfer(uint8_t leg, const uint8_t *out)
{
	PORTA &= (uint8_t)~(1 << leg);
	_delay_us(20);
	for (uint8_t i = 0; i < TF_XFER; i++)
		reply[leg][i] = spi(out[i]);
	PORTA |= (uint8_t)(1 << leg);
	_delay_us(20);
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
	uint8_t out[TF_XFER];

	DDRA = 0x3F;
	PORTA = 0x3F;
	DDRB = (1 << PB0) | (1 << PB1) | (1 << PB2);
	PORTB = (1 << PB0);
	SPCR = (1 << SPE) | (1 << MSTR) | (1 << SPR0);
	ADCSRA = (1 << ADEN) | 7;
	UCSR0A = (1 << U2X0);
	UBRR0H = 0;
	UBRR0L = 16;
	UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
	UCSR0B = (1 << RXEN0) | (1 << TXEN0) | (1 << RXCIE0);
	sei();
	for (;;) {
		uint8_t c = getc_wait();

		if (c == 'P') {
			putc_wait('p');
		} else if (c == 'R') {
			for (uint8_t leg = 0; leg < 6; leg++) {
				out[0] = 'W';
				for (uint8_t i = 1; i < 7; i++)
					out[i] = getc_wait();
				out[7] = 0;
				xfer(leg, out);
			}
			putc_wait('r');
		} else if (c == 'C') {
			uint8_t mask = getc_wait();

			for (uint8_t leg = 0; leg < 6; leg++) {
				out[0] = (mask >> leg) & 1 ? 'C' : 'Q';
				xfer(leg, out);
			}
			putc_wait('c');
		} else if (c == 'M') {
			out[0] = 'Q';
			for (uint8_t leg = 0; leg < 6; leg++)
				xfer(leg, out);
			putc_wait('m');
			for (uint8_t leg = 0; leg < 6; leg++)
				for (uint8_t i = 0; i < 7; i++)
					putc_wait(reply[leg][i]);
			for (uint8_t ch = 0; ch < 3; ch++) {
				uint16_t v = adc(ch);

				putc_wait((uint8_t)v);
				putc_wait((uint8_t)(v >> 8));
			}
		}
	}
}
