/* STM32F4DISCOVERY pins used by ORVS (README "Wiring"):
 *   PA0  user button (board pull-down, high when pressed)
 *   PA2  USART2 TX (AF7) -> USB-serial RX      PA3 USART2 RX (AF7) <- USB-serial TX
 *   PA5  SPI1 SCK (AF5)   PA6 SPI1 MISO (AF5)   PA7 SPI1 MOSI (AF5)
 *   PA8  ADC chip select (push-pull output, idle high; free on the Discovery)
 *   PD12 green LED: measuring, valid angles     PD13 orange: no signal / saturated
 *   PD14 red: fault (table refused, clock fallback, overrun)   PD15 blue: toggles per frame */
#ifndef ORVS_STM32_BOARD_H
#define ORVS_STM32_BOARD_H

#include <stdint.h>

enum { ORVS_LED_GREEN = 12, ORVS_LED_ORANGE = 13, ORVS_LED_RED = 14, ORVS_LED_BLUE = 15 };
#define ORVS_PIN_BUTTON 0u
#define ORVS_PIN_USART_TX 2u
#define ORVS_PIN_USART_RX 3u
#define ORVS_PIN_SCK 5u
#define ORVS_PIN_MISO 6u
#define ORVS_PIN_MOSI 7u
#define ORVS_PIN_CS 8u

typedef enum { ORVS_GPIO_IN = 0, ORVS_GPIO_OUT = 1, ORVS_GPIO_AF = 2 } orvs_gpio_mode_t;

void orvs_gpio_mode(uint32_t port_base, uint32_t pin, orvs_gpio_mode_t mode, uint32_t af);
void orvs_gpio_set(uint32_t port_base, uint32_t pin, int high);

/* Clocks GPIOA/GPIOD, LEDs off, button input. */
void orvs_board_init(void);
void orvs_led(int led, int on);
void orvs_led_toggle(int led);
int orvs_button_pressed(void);

#endif
