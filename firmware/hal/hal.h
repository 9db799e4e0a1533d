/* Hardware abstraction: the only calls the firmware logic makes to hardware. */
#ifndef HAL_H
#define HAL_H

#include <stdint.h>

/*
 * Three implementations: hal_avr_master.c (ATmega128), hal_avr_leg.c
 * (ATmega8), both with hal_avr_common.c (watchdog, ADC), and hal_host.c
 * (fakes for the host unit tests, with controls in hal_host.h). Each chip
 * implements only its own section; a logic module calling the other chip's
 * function fails to link.
 */

/* ---- both chips ---------------------------------------------------- */
void hal_init(void);
uint16_t hal_millis(void);		/* wraps every 65.536 s */
void hal_wdt_kick(void);		/* the AVR hardware watchdog */
void hal_adc_start(uint8_t channel);	/* one 10-bit conversion */
uint8_t hal_adc_busy(void);
uint16_t hal_adc_value(void);		/* result of the last conversion */

/* ---- master (ATmega128) -------------------------------------------- */
int16_t hal_uart_getc(void);		/* next received byte, -1 if none */
uint8_t hal_uart_tx_free(void);		/* bytes free in the transmit ring */
void hal_uart_write(const uint8_t *p, uint8_t n); /* caller checked room */
uint8_t hal_uart_take_errors(void);	/* RP_ERRORS_RX_OVERFLOW/UART_ERROR */
/* Chip select of leg 0..5 low, then its first byte (preloaded in the
 * slave: no gap needed). One call, so no compiler-scheduled work can land
 * between the select and the first clock. */
uint8_t hal_spi_first(uint8_t leg, uint8_t out);
void hal_leg_deselect(void);		/* every chip select high */
/* One full-duplex byte. Waits first until LL_GAP_US have passed since the
 * previous byte to the same leg, so work done between calls is free. */
uint8_t hal_spi_xfer(uint8_t out);
uint8_t hal_eeprom_busy(void);
uint8_t hal_eeprom_read(uint16_t addr);
void hal_eeprom_write(uint16_t addr, uint8_t value); /* starts a write */

/* ---- leg (ATmega8) -------------------------------------------------- */
/* Copies the bytes received since the last call once the master has
 * released SS, and re-arms the slave; returns their number (0: nothing
 * new or still selected). */
uint8_t hal_slave_take(uint8_t *rx, uint8_t max);
/* Sets the reply shifted out during the next select window; returns 0
 * (nothing changed) while the master is selecting this leg: retry. */
uint8_t hal_slave_set_reply(const uint8_t *tx, uint8_t n);
uint8_t hal_foot_closed(void);		/* raw switch level, 1 = closed */
/* Pulse widths (us, 0 = no pulse) from the next 20 ms servo frame on. */
void hal_servo_set(const uint16_t width_us[3]);

#endif
