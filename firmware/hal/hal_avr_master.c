/* ATmega128 HAL: USART0 115200 on rings, SPI master, ADC, ms tick, EEPROM. */
#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>
#include <util/atomic.h>
#include "hal.h"
#include "leg_link.h"
#include "ragno_protocol.h"
#include "ring.h"

/* 16 MHz cannot make 115200 exactly: U2X with UBRR 16 gives 117647 baud,
 * +2.1 %, inside what an 8N1 receiver takes (see docs/firmware.md). */
#define BAUD RP_BAUD
#define BAUD_TOL 3
#include <util/setbaud.h>

/* Pins: USART0 PE0/PE1 (Bluetooth module), SPI PB0 SS (kept output high
 * so the SPI stays master), PB1 SCK, PB2 MOSI, PB3 MISO, leg chip selects
 * PC0..PC5 (active low), accelerometer x/y and gyro on ADC0..ADC2. */
#define LEG_CS_MASK 0x3Fu

static ring_t rx_ring;
static ring_t tx_ring;
static volatile uint8_t uart_errors;
static volatile uint16_t ms_ticks;

void hal_init(void)
{
	wdt_enable(WDTO_120MS);
	ring_init(&rx_ring);
	ring_init(&tx_ring);

	/* U2X before UBRR: simavr computes the bit time when UBRR0L is
	 * written and would otherwise run the link at half speed. */
#if USE_2X
	UCSR0A = (1 << U2X0);
#else
	UCSR0A = 0;
#endif
	UBRR0H = UBRRH_VALUE;
	UBRR0L = UBRRL_VALUE;
	UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
	UCSR0B = (1 << RXEN0) | (1 << TXEN0) | (1 << RXCIE0);

	PORTC |= LEG_CS_MASK;
	DDRC |= LEG_CS_MASK;
	PORTB |= (1 << PB0);
	DDRB |= (1 << PB0) | (1 << PB1) | (1 << PB2);
	/* Mode 0, fosc/16 = 1 MHz: an 8 MHz slave needs SCK < fosc/4. */
	SPCR = (1 << SPE) | (1 << MSTR) | (1 << SPR0);
	/* Timer1 free-running at 2 MHz (normal mode): the SPI gap clock. */
	TCCR1A = 0;
	TCCR1B = (1 << CS11);

	/* Timer0 CTC at 1 kHz: 16 MHz / 64 / 250. */
	OCR0 = 249;
	TCCR0 = (1 << WGM01) | (1 << CS02);
	TIMSK |= (1 << OCIE0);

	ADCSRA = (1 << ADEN) | (1 << ADPS2) | (1 << ADPS1) | (1 << ADPS0);
	sei();
}

ISR(TIMER0_COMP_vect)
{
	ms_ticks++;
}

ISR(USART0_RX_vect)
{
	uint8_t st = UCSR0A;
	uint8_t d = UDR0;

	if (st & ((1 << FE0) | (1 << DOR0)))
		uart_errors |= RP_ERRORS_UART_ERROR;
	if (!ring_put(&rx_ring, d))
		uart_errors |= RP_ERRORS_RX_OVERFLOW;
}

ISR(USART0_UDRE_vect)
{
	int16_t c = ring_get(&tx_ring);

	if (c < 0)
		UCSR0B &= (uint8_t)~(1 << UDRIE0);
	else
		UDR0 = (uint8_t)c;
}

uint16_t hal_millis(void)
{
	uint16_t t;

	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
		t = ms_ticks;
	}
	return t;
}

int16_t hal_uart_getc(void)
{
	return ring_get(&rx_ring);
}

uint8_t hal_uart_tx_free(void)
{
	return ring_free(&tx_ring);
}

void hal_uart_write(const uint8_t *p, uint8_t n)
{
	while (n--)
		ring_put(&tx_ring, *p++);
	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
		UCSR0B |= (1 << UDRIE0);
	}
}

uint8_t hal_uart_take_errors(void)
{
	uint8_t e;

	ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
		e = uart_errors;
		uart_errors = 0;
	}
	return e;
}

/* Timer1 tick (0.5 us) from which the selected leg can take a byte. */
static uint16_t spi_ready;

uint8_t hal_spi_first(uint8_t leg, uint8_t out)
{
	PORTC &= (uint8_t)~(1u << leg);
	/* Its first byte is preloaded, so no gap: only LL_SELECT_US for the
	 * slave to see SS low (and to finish a reply update it may have
	 * begun just before). */
	spi_ready = (uint16_t)(TCNT1 + 2u * LL_SELECT_US);
	return hal_spi_xfer(out);
}

void hal_leg_deselect(void)
{
	PORTC |= LEG_CS_MASK;
}

uint8_t hal_spi_xfer(uint8_t out)
{
	uint8_t in;

	/* The slave reloads SPDR in its interrupt: wait until LL_GAP_US
	 * after the previous byte. Whatever the caller did since counts, so
	 * work placed between bytes is free. Only the main loop uses Timer1
	 * (no ISR shares its TEMP register). */
	while ((int16_t)(TCNT1 - spi_ready) < 0)
		;
	SPDR = out;
	while (!(SPSR & (1 << SPIF)))
		;
	in = SPDR;
	spi_ready = (uint16_t)(TCNT1 + 2u * LL_GAP_US);
	return in;
}

uint8_t hal_eeprom_busy(void)
{
	return !eeprom_is_ready();
}

uint8_t hal_eeprom_read(uint16_t addr)
{
	return eeprom_read_byte((const uint8_t *)addr);
}

void hal_eeprom_write(uint16_t addr, uint8_t value)
{
	/* Returns once the write has started; poll hal_eeprom_busy(). */
	eeprom_write_byte((uint8_t *)addr, value);
}
