/* Host HAL: fakes of every hal.h call, driven through hal_host.h. */
#include <string.h>
#include "hal.h"
#include "hal_host.h"

host_hw_t host;

void host_reset(void)
{
	memset(&host, 0, sizeof(host));
	memset(host.eeprom, 0xFF, sizeof(host.eeprom));
	host.tx_free = 255;
	host.selected = -1;
}

void host_uart_feed(const uint8_t *p, size_t n)
{
	if (n > HOST_UART_CAP - host.rx_len)
		n = HOST_UART_CAP - host.rx_len;
	memcpy(host.rx + host.rx_len, p, n);
	host.rx_len += n;
}

size_t host_uart_take(uint8_t *out, size_t max)
{
	size_t n = host.tx_len < max ? host.tx_len : max;

	memcpy(out, host.tx, n);
	memmove(host.tx, host.tx + n, host.tx_len - n);
	host.tx_len -= n;
	return n;
}

void hal_init(void)
{
}

uint16_t hal_millis(void)
{
	return host.ms;
}

void hal_wdt_kick(void)
{
	host.wdt_kicks++;
}

void hal_adc_start(uint8_t channel)
{
	host.adc_ch = channel & 7u;
}

uint8_t hal_adc_busy(void)
{
	return 0;
}

uint16_t hal_adc_value(void)
{
	return host.adc[host.adc_ch];
}

int16_t hal_uart_getc(void)
{
	if (host.rx_pos >= host.rx_len)
		return -1;
	return host.rx[host.rx_pos++];
}

uint8_t hal_uart_tx_free(void)
{
	return host.tx_free;
}

void hal_uart_write(const uint8_t *p, uint8_t n)
{
	if (n > HOST_UART_CAP - host.tx_len)
		n = (uint8_t)(HOST_UART_CAP - host.tx_len);
	memcpy(host.tx + host.tx_len, p, n);
	host.tx_len += n;
}

uint8_t hal_uart_take_errors(void)
{
	uint8_t e = host.uart_errors;

	host.uart_errors = 0;
	return e;
}

uint8_t hal_spi_first(uint8_t leg, uint8_t out)
{
	host.selected = leg;
	if (host.on_select)
		host.on_select(leg);
	return hal_spi_xfer(out);
}

void hal_leg_deselect(void)
{
	host.selected = -1;
	if (host.on_select)
		host.on_select(-1);
}

uint8_t hal_spi_xfer(uint8_t out)
{
	host.spi_bytes++;
	return host.on_xfer ? host.on_xfer(out) : 0xFF;
}

uint8_t hal_eeprom_busy(void)
{
	return 0;
}

uint8_t hal_eeprom_read(uint16_t addr)
{
	return addr < HOST_EEPROM_SIZE ? host.eeprom[addr] : 0xFF;
}

void hal_eeprom_write(uint16_t addr, uint8_t value)
{
	host.eeprom_writes++;
	if (addr < HOST_EEPROM_SIZE && !host.eeprom_fail)
		host.eeprom[addr] = value;
}

uint8_t hal_slave_take(uint8_t *rx, uint8_t max)
{
	uint8_t n = host.slave_n, i;

	if (host.slave_selected || !n)
		return 0;
	for (i = 0; i < n && i < max; i++)
		rx[i] = host.slave_rx[i];
	host.slave_n = 0;
	return n;
}

uint8_t hal_slave_set_reply(const uint8_t *tx, uint8_t n)
{
	if (host.slave_selected || host.slave_n)
		return 0;
	memcpy(host.slave_tx, tx, n < sizeof(host.slave_tx) ? n : 16u);
	host.slave_replies++;
	return 1;
}

uint8_t hal_foot_closed(void)
{
	return host.foot;
}

void hal_servo_set(const uint16_t width_us[3])
{
	memcpy(host.servo, width_us, sizeof(host.servo));
	host.servo_sets++;
}
