// The REST calls of signing in (app/api/routes/auth.py) and of the Access page (access.py),
// one typed function each. Every one throws an ApiError carrying the server's `detail`.
import { api, call } from "./client";
import type { ApiTokenCreate, UserCreate, UserUpdate } from "./types";

/** Who this browser is signed in as (never a 401: `signed_in` says it). */
export const getMe = () => call(api.GET("/api/auth/me"));
/** Sign in with a name and password; a wrong one is a 401 that belongs to this call. */
export const signIn = (name: string, password: string) =>
  call(api.POST("/api/auth/login", { body: { name, password } }), { ownUnauthorized: true });
export const signOut = () => call(api.POST("/api/auth/logout"));
export const changePassword = (currentPassword: string, newPassword: string) =>
  call(api.POST("/api/auth/password", { body: { current_password: currentPassword, new_password: newPassword } }), {
    ownUnauthorized: true,
  });

export const listTokens = () => call(api.GET("/api/tokens"));
/** The answer holds the token itself: the only time the server shows it. */
export const createToken = (body: ApiTokenCreate) => call(api.POST("/api/tokens", { body }));
export const revokeApiToken = (id: number) => call(api.DELETE("/api/tokens/{token_id}", { params: { path: { token_id: id } } }));

export const listUsers = () => call(api.GET("/api/users"));
export const createUser = (body: UserCreate) => call(api.POST("/api/users", { body }));
export const updateUser = (id: number, changes: UserUpdate) =>
  call(api.PATCH("/api/users/{user_id}", { params: { path: { user_id: id } }, body: changes }));
export const deleteUser = (id: number) => call(api.DELETE("/api/users/{user_id}", { params: { path: { user_id: id } } }));
