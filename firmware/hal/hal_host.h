/* Controls of the host HAL fakes used by the unit tests and fuzzers. */
#ifndef HAL_HOST_H
#define HAL_HOST_H

#include <stddef.h>
#include <stdint.h>

#define HOST_UART_CAP 65536u
#define HOST_EEPROM_SIZE 4096u

/* SPI: the test decides what each selected leg answers. */
typedef void (*host_select_fn)(int leg);	/* -1 = deselect */
typedef uint8_t (*host_xfer_fn)(uint8_t out);

typedef struct {
	uint16_t ms;			/* hal_millis() */
	/* master UART */
	uint8_t rx[HOST_UART_CAP];
	size_t rx_len, rx_pos;
	uint8_t tx[HOST_UART_CAP];
	size_t tx_len;
	uint8_t tx_free;		/* hal_uart_tx_free() */
	uint8_t uart_errors;
	/* SPI master */
	host_select_fn on_select;
	host_xfer_fn on_xfer;
	int selected;			/* -1 = none */
	unsigned long spi_bytes;
	/* EEPROM */
	uint8_t eeprom[HOST_EEPROM_SIZE];
	unsigned eeprom_writes;
	uint8_t eeprom_fail;		/* writes are silently lost */
	/* ADC */
	uint16_t adc[8];
	uint8_t adc_ch;
	/* leg */
	uint8_t foot;
	uint8_t slave_rx[16];
	uint8_t slave_n;
	uint8_t slave_selected;
	uint8_t slave_tx[16];
	unsigned slave_replies;
	uint16_t servo[3];
	unsigned servo_sets;
	unsigned wdt_kicks;
} host_hw_t;

extern host_hw_t host;

/* Power-on state: empty UART, erased EEPROM (0xFF), tx ring free. */
void host_reset(void);
void host_uart_feed(const uint8_t *p, size_t n);
/* Moves what the firmware sent into out, returns its length. */
size_t host_uart_take(uint8_t *out, size_t max);

#endif
